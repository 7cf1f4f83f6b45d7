"""The FMU tests use the public harness, ``orchestrator.testing``, as users do.

The ``fmu_harness`` fixture reaches every pytest run through the package's ``pytest11`` entry point once the
package is (re)installed; importing it here makes the tests independent of that (a conftest fixture simply
overrides the plugin's, and loading the module as a second plugin would be refused as a duplicate).
"""

from orchestrator.testing import fmu_harness  # noqa: F401
