"""``cosim simulate``: one FMU on its own, parameters and inputs from the command line or a CSV table."""

from __future__ import annotations

import argparse
from collections.abc import Sequence
from pathlib import Path

from ..errors import CosimError, InterruptedRun, SimulationError, UsageError
from ..params import split_assignment
from ..runner import FmuRunner, experiment_defaults
from ..tables import INTERPOLATIONS
from .run import add_load_arguments, add_solver_arguments, solver_options
from .subcommands import FMPY_OUTPUT_INTERVAL, add_subcommand, fmpy_output_interval
from .types import number

SIMULATE_EXAMPLE = """examples:
  cosim simulate IfntsmController.fmu --param law=0 --param use_eso=false --input theta=0.1 \\
      --stop-time 5 --step 0.001 --output controller.csv --variables 'M_cmd' 's_*'
  cosim simulate BwbAircraft.fmu --input commands.csv --interpolation linear --stop-time 10

--input takes a CSV file (a header with a 'time' column and one column per FMU input) or NAME=VALUE (a
constant); inputs not given keep their start values. Rows: t0 and every step; an output with direct
feedthrough shows its value for the inputs at that time. Exit codes: 0 ok, 1 error, 2 usage.
"""


def register_simulate(sub, common) -> None:
    """Add ``cosim simulate`` to the ``cosim`` parser (``sub``: its subparsers; ``common``: shared options)."""
    p = add_subcommand(
        sub,
        "simulate",
        common,
        cmd_simulate,
        "simulate one FMU on its own",
        "Run one FMI 2.0 co-simulation FMU with parameters and inputs from the command line or a CSV table; "
        "results are written as the run goes.",
        SIMULATE_EXAMPLE,
    )
    p.set_defaults(supervised=True)  # from the shell, the run goes in a child process (orchestrator.supervisor)
    p.add_argument("fmu", type=Path, help="the .fmu file")
    p.add_argument("--input", "-i", "--input-file", action="append", default=[], metavar="CSV|NAME=VALUE",
                   help="input table (CSV with a 'time' column) or a constant input; repeatable "
                   "(--input-file: fmpy's spelling)")  # fmt: skip
    p.add_argument("--interpolation", choices=INTERPOLATIONS, default="auto",
                   help="between table rows: auto (default: continuous Real inputs linear, discrete inputs and "
                   "tunable parameters held), or hold / linear for every column")  # fmt: skip
    add_load_arguments(p, ssp=False)
    add_solver_arguments(p)
    p.add_argument("--param", action="append", default=[], metavar="NAME=VALUE",
                   help="set a parameter before initialization (repeatable)")  # fmt: skip
    p.add_argument("--start-values", nargs="+", action="append", default=[], metavar="NAME VALUE",
                   help="fmpy's spelling of --param, name-value pairs: --start-values law 0 use_eso 0")  # fmt: skip
    p.add_argument("--start-time", type=number, metavar="S", help="default: DefaultExperiment or 0")
    p.add_argument("--stop-time", type=number, metavar="S", help="default: DefaultExperiment or 1")
    p.add_argument("--step", "--step-size", type=number, metavar="S",
                   help="communication step (default: DefaultExperiment stepSize or 0.001); --step-size: fmpy's "
                   "spelling")  # fmt: skip
    p.add_argument("--output-interval", type=fmpy_output_interval, metavar="S", help=FMPY_OUTPUT_INTERVAL)
    p.add_argument("--output", "-o", "--output-file", type=Path, metavar="CSV",
                   help="results file (default: <fmu name>.csv); --output-file: fmpy's spelling")  # fmt: skip
    p.add_argument("--variables", "--output-variables", nargs="+", action="append", default=[], metavar="PATTERN",
                   help="names or glob patterns of the variables to record (default: every output); "
                   "--output-variables: fmpy's spelling")  # fmt: skip


def _assignments(texts: Sequence[str], option: str) -> dict[str, str]:
    """``NAME=VALUE`` texts as ``{name: value}`` (later wins); a malformed one is a UsageError (exit 1, as ever)."""
    return dict(split_assignment(text, option) for text in texts)


def _start_values(groups: Sequence[Sequence[str]]) -> dict[str, str]:
    """``--start-values NAME VALUE ...`` (fmpy's form) as ``{name: value}``; an odd count is a UsageError."""
    words = [w for group in groups for w in group]
    if len(words) % 2:
        raise UsageError(f"--start-values: expected NAME VALUE pairs, got {len(words)} words ({' '.join(words)})")
    return dict(zip(words[::2], words[1::2], strict=True))


def _cli_inputs(texts: Sequence[str]) -> list:
    """``--input`` values: existing files are CSV tables, ``NAME=VALUE`` constants."""
    tables, constants = [], []
    for text in texts:
        if Path(text).is_file():
            tables.append(Path(text))
        elif "=" in text:
            constants.append(text)
        else:
            raise CosimError(f"--input '{text}': no such file; give a CSV table or NAME=VALUE")
    return [*tables, _assignments(constants, "--input")]


def cmd_simulate(args: argparse.Namespace) -> int:
    """``cosim simulate``: one run, CSV streamed, one summary line."""
    output = args.output or Path(args.fmu.stem + ".csv")
    variables = [v for group in args.variables for v in group] or None
    params = {**_start_values(args.start_values), **_assignments(args.param, "--param")}
    with FmuRunner(args.fmu, params, validation=args.validation, solver=solver_options(args)) as fmu:
        start, stop, h = experiment_defaults(fmu, args.start_time, args.stop_time, args.step)
        try:
            fmu.simulate(
                stop, h, start_time=start, inputs=_cli_inputs(args.input), interpolation=args.interpolation,
                outputs=variables, output=output, keep=False, handle_signals=True,
            )  # fmt: skip
        except (InterruptedRun, SimulationError) as exc:
            if fmu.info is not None:
                exc.results_path = output  # the CLI says where the rows up to the failure are
            raise
        info, ended = fmu.info, fmu.ended
    if not args.quiet:
        if ended is not None:
            print(f"ended: {ended.component} ended the simulation at t={ended.time:.10g} s (fmi2Terminated)")
        wall = info.wall_time
        rtf = f"{(info.stop_time - info.start_time) / wall:.3g}" if wall > 0 else "inf"
        print(
            f"ok: {info.steps} steps of {info.step:g} s, {info.stop_time - info.start_time:g} s simulated in "
            f"{wall:.3g} s wall (real-time factor {rtf}); {info.rows} rows in {output}"
        )
    return 0
