"""The paper's configurations (Section 4) as named parameter dictionaries for ``models.ssp``.

A configuration is a controller law (NTSM, FNTSM, IFNTSM; Table 3), with or without the ESO (law 20 or 15), a
plant case (nominal, or the boundary uncertainty k_I = k_C = +-30 % with the CG offset [10, 2, 2] % c_A from
5 s: the parameter sets ``nominal``, ``uncertain_plus``, ``uncertain_minus`` of ``models.ssp``) and the readings
of the paper's ambiguities (``docs/prototype.md``, ``docs/reproduction.md``):

* the unit of the sliding-surface error: degrees (``error_scale = 180/pi``, the default) or radians (``1``);
  Table 3's epsilon and sigma are then in those units;
* the observer input: the acceleration of the achieved moment B U_ach (default, ``eso_input_measured``) or of
  the commanded one B U_cmd (the paper's literal eq. 17);
* the switching gain epsilon of every channel (Figs. 14-15: 6, 10, 20; Table 3: 20);
* Table 3's FNTSM row gives m and n but no gamma: ``fntsm`` reads it as eq. (12) with gamma = 0 (the controller's
  law 1, m and n unused); ``fntsm_mn`` as s = e + e^(mh/ng) + (1/beta) e'^(h/g) (law 2 with alpha = 0).

Names are ``<law>[-eso]-<plant>[-rad][-bucmd][-eps<value>]``, e.g. ``ifntsm-eso-plus``, ``ntsm-nominal``,
``ifntsm-eso-plus-rad-eps6``; ``default`` is the SSP's own default (IFNTSM-ESO, +30 %, nothing overridden);
``nominal``, ``uncertain_plus`` and ``uncertain_minus`` are aliases of ``ifntsm-eso-<plant>``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from orchestrator import CosimError

DEGREES = 180.0 / math.pi  # error_scale of the degree reading
LAWS = {"ntsm": 0, "fntsm": 1, "ifntsm": 2, "fntsm_mn": 2}  # name -> controller.law
LAW_LABELS = {"ntsm": "NTSM", "fntsm": "FNTSM", "ifntsm": "IFNTSM", "fntsm_mn": "FNTSM(m,n)"}
PLANTS = {"nominal": "nominal", "plus": "uncertain_plus", "minus": "uncertain_minus"}  # name -> parameter set
PLANT_LABELS = {"nominal": "nominal plant", "plus": "+30 % uncertainty", "minus": "-30 % uncertainty"}
ALIASES = {"nominal": "ifntsm-eso-nominal", "uncertain_plus": "ifntsm-eso-plus", "uncertain_minus": "ifntsm-eso-minus"}
DEFAULT_NAME = "default"


class ScenarioError(CosimError, ValueError):
    """A configuration name that does not parse; the message says the grammar and gives examples."""


@dataclass(frozen=True)
class Run:
    """One simulation: a name (file stem), parameter values and parameter sets of ``models.ssp``.

    ``params`` is a tuple of ``(component.variable, value)`` pairs so that the run is hashable and picklable.
    """

    name: str
    params: tuple[tuple[str, object], ...] = ()
    parameter_sets: tuple[str, ...] = ()
    label: str = ""

    def params_dict(self) -> dict[str, object]:
        return dict(self.params)


@dataclass(frozen=True)
class Scenario:
    """A configuration of Section 4 (see the module docstring for every field's meaning)."""

    law: str = "ifntsm"
    eso: bool = True
    plant: str = "plus"
    radians: bool = False
    eso_input_command: bool = False
    epsilon: float | None = None  # None: Table 3's 20 from the SSP
    extra: tuple[tuple[str, object], ...] = ()

    def __post_init__(self) -> None:
        if self.law not in LAWS:
            raise ScenarioError(f"law '{self.law}' is not one of {', '.join(LAWS)}")
        if self.plant not in PLANTS:
            raise ScenarioError(f"plant '{self.plant}' is not one of {', '.join(PLANTS)}")
        if self.epsilon is not None and not (math.isfinite(self.epsilon) and self.epsilon > 0.0):
            raise ScenarioError(f"epsilon {self.epsilon} must be a positive number")

    @property
    def name(self) -> str:
        parts = [self.law] + (["eso"] if self.eso else []) + [self.plant]
        parts += ["rad"] if self.radians else []
        parts += ["bucmd"] if self.eso_input_command else []
        parts += [f"eps{self.epsilon:g}"] if self.epsilon is not None else []
        return "-".join(parts)

    @property
    def label(self) -> str:
        text = LAW_LABELS[self.law] + ("-ESO" if self.eso else "") + ", " + PLANT_LABELS[self.plant]
        text += ", e in rad" if self.radians else ""
        text += ", ESO fed B U_cmd" if self.eso_input_command else ""
        return text + (f", epsilon = {self.epsilon:g}" if self.epsilon is not None else "")

    def params(self) -> dict[str, object]:
        """Parameter values (qualified names) that make ``models.ssp`` run this configuration."""
        p: dict[str, object] = {
            "controller.law": LAWS[self.law],
            "controller.use_eso": self.eso,
            "controller.error_scale": 1.0 if self.radians else DEGREES,
            "controller.eso_input_measured": not self.eso_input_command,
        }
        if self.law == "fntsm_mn":
            p.update({"controller.alpha": 0.0, "controller.gamma": 1.0})
        if self.epsilon is not None:
            p.update({f"controller.epsilon_{ch}": float(self.epsilon) for ch in ("phi", "theta", "psi")})
        p.update(dict(self.extra))
        return p

    def parameter_sets(self) -> tuple[str, ...]:
        return (PLANTS[self.plant],)

    def run(self) -> Run:
        return Run(self.name, tuple(self.params().items()), self.parameter_sets(), self.label)


DEFAULT_RUN = Run(DEFAULT_NAME, (), (), "the SSP's defaults (models.ssp: IFNTSM-ESO, +30 % uncertainty, e in degrees)")

GRAMMAR = (
    "expected <law>[-eso]-<plant>[-rad][-bucmd][-eps<value>] with law in ntsm, fntsm, fntsm_mn, ifntsm and plant "
    "in nominal, plus, minus (e.g. ifntsm-eso-plus, ntsm-nominal, ifntsm-eso-plus-rad-eps6), or 'default'"
)


def parse_scenario(name: str) -> Scenario | None:
    """The configuration called ``name`` (see the module docstring); ``None`` for ``default``.

    Raises
    ------
    ScenarioError
        When the name does not follow the grammar.
    """
    text = ALIASES.get(name.strip(), name.strip())
    if text == DEFAULT_NAME:
        return None
    tokens = text.split("-")
    if len(tokens) < 2 or tokens[0] not in LAWS:
        raise ScenarioError(f"scenario '{name}': {GRAMMAR}")
    law, rest = tokens[0], tokens[1:]
    eso = bool(rest) and rest[0] == "eso"
    rest = rest[1:] if eso else rest
    if not rest or rest[0] not in PLANTS:
        raise ScenarioError(f"scenario '{name}': {GRAMMAR}")
    kwargs: dict[str, object] = {}
    for tok in rest[1:]:
        if tok == "rad" and "radians" not in kwargs:
            kwargs["radians"] = True
        elif tok == "bucmd" and "eso_input_command" not in kwargs:
            kwargs["eso_input_command"] = True
        elif tok.startswith("eps") and "epsilon" not in kwargs:
            try:
                kwargs["epsilon"] = float(tok[3:])
            except ValueError:
                raise ScenarioError(f"scenario '{name}': '{tok}' is not eps<number>") from None
        else:
            raise ScenarioError(f"scenario '{name}': unexpected or repeated '{tok}'; {GRAMMAR}")
    return Scenario(law=law, eso=eso, plant=rest[0], **kwargs)


def run_for(name: str) -> Run:
    """The :class:`Run` of a configuration name (``default``: nothing overridden)."""
    scenario = parse_scenario(name)
    return DEFAULT_RUN if scenario is None else scenario.run()


def named_scenarios() -> list[Scenario]:
    """The configurations Section 4 uses, in the order of its figures (what ``cosim scenario --list`` shows)."""
    out = [Scenario(law, eso=False, plant="nominal") for law in ("ntsm", "fntsm", "ifntsm")]
    out += [Scenario(law, eso=False, plant="plus") for law in ("ntsm", "fntsm", "ifntsm")]
    out += [Scenario("ifntsm", plant="plus"), Scenario("ifntsm", plant="minus"), Scenario("ntsm", plant="plus")]
    out += [Scenario("ifntsm", plant="plus", epsilon=e) for e in (6.0, 10.0)]  # 20: ifntsm-eso-plus
    return out
