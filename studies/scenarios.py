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

What ``cosim scenario`` prints and puts in its figures' titles is :func:`describe_loop` of the values the loaded
system will run with, not this name: a user's own controller or ``--param`` shows as what it is.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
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


DEFAULT_RUN = Run(DEFAULT_NAME, (), (), "")  # labelled from the SSP's own values (describe_loop)

GRAMMAR = (
    "expected <law>[-eso]-<plant>[-rad][-bucmd][-eps<value>] with law in ntsm, fntsm, fntsm_mn, ifntsm and plant "
    "in nominal, plus, minus (e.g. ifntsm-eso-plus, ntsm-nominal, ifntsm-eso-plus-rad-eps6), or 'default'"
)


def _percent(x: float) -> str:
    return f"{100.0 * x:+.3g} %"


def _plant_label(get: Callable[[str, str], object | None]) -> str:
    k_i, k_c = (float(get("plant", v) or 0.0) for v in ("k_I", "k_C"))
    cg = any(float(get("plant", v) or 0.0) != 0.0 for v in ("dx_cg", "dy_cg", "dz_cg"))
    t_u = get("plant", "t_uncertainty")
    when = f" from {float(t_u):g} s" if t_u is not None else ""
    if k_i == 0.0 and k_c == 0.0:
        return f"nominal plant{', CG offset' + when if cg else ''}"
    text = f"{_percent(k_i)} uncertainty" if k_i == k_c else f"k_I {_percent(k_i)}, k_C {_percent(k_c)}"
    return text + (" and CG offset" if cg else "") + when


def _controller_label(get: Callable[[str, str], object | None], model: str | None) -> list[str]:
    law = get("controller", "law")
    names = {v: LAW_LABELS[k] for k, v in LAWS.items() if k != "fntsm_mn"}
    if law is None or int(law) not in names:
        return [f"controller {model}" if model else "controller of the SSP"]
    parts = [names[int(law)] + ("-ESO" if _truthy(get("controller", "use_eso")) else "")]
    scale = get("controller", "error_scale")
    if scale is not None:
        scale = float(scale)
        parts.append(
            "e in degrees" if math.isclose(scale, DEGREES) else "e in rad" if scale == 1.0 else f"e x {scale:g}"
        )
    if get("controller", "eso_input_measured") is not None and not _truthy(get("controller", "eso_input_measured")):
        parts.append("ESO fed B U_cmd")
    eps = [get("controller", f"epsilon_{ch}") for ch in ("phi", "theta", "psi")]
    if all(e is not None for e in eps) and any(float(e) != 20.0 for e in eps):
        shown = {f"{float(e):g}" for e in eps}
        parts.append("epsilon = " + ("/".join(f"{float(e):g}" for e in eps) if len(shown) > 1 else shown.pop()))
    return parts


DESCRIBED = {
    "controller": (
        "law",
        "use_eso",
        "error_scale",
        "eso_input_measured",
        "epsilon_phi",
        "epsilon_theta",
        "epsilon_psi",
    ),
    "plant": ("k_I", "k_C", "dx_cg", "dy_cg", "dz_cg", "t_uncertainty"),
}


def describe_loop(
    get: Callable[[str, str], object | None], model: str | None = None, overrides: Sequence[str] = ()
) -> str:
    """A label of the loop as it will run, from its values (not from the configuration's name).

    ``get(component, variable)``: the value in effect (bindings, parameter sets, ``--param``, else the FMU's
    start value) or ``None`` when the variable does not exist; ``model``: the controller FMU's model name, for a
    controller that is not the paper's; ``overrides``: the user's ``COMP.VAR=VALUE`` texts, those the label does
    not already say appended. E.g. "IFNTSM-ESO, e in degrees, +30 % uncertainty and CG offset from 5 s".
    """
    parts = _controller_label(get, model) + [_plant_label(get)]
    for text in overrides:
        comp, _, var = text.partition("=")[0].strip().partition(".")
        if var not in DESCRIBED.get(comp, ()):
            parts.append(text.strip())
    return ", ".join(parts)


def _truthy(v: object) -> bool:
    return str(v).strip().lower() in ("1", "true", "yes", "on") if isinstance(v, str) else bool(v)


def scenario_hint(name: str) -> str:
    """Advice for a name that is not a configuration: the closest ones (``did you mean``)."""
    from orchestrator import did_you_mean

    known = [DEFAULT_NAME, *ALIASES, *(s.name for s in named_scenarios())]
    return did_you_mean(name, known)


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
        raise ScenarioError(f"scenario '{name}'{scenario_hint(name)}: {GRAMMAR}")
    law, rest = tokens[0], tokens[1:]
    eso = bool(rest) and rest[0] == "eso"
    rest = rest[1:] if eso else rest
    if not rest or rest[0] not in PLANTS:
        raise ScenarioError(f"scenario '{name}'{scenario_hint(name)}: {GRAMMAR}")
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
            raise ScenarioError(f"scenario '{name}'{scenario_hint(name)}: unexpected or repeated '{tok}'; {GRAMMAR}")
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
