"""The one registry of policy names: ``make(name, context, **options)``, ``available()``, ``resolve(spec)``.

Where names come from (all of them present whatever was imported first):

* the classical and neuro-robust controllers, built by their name table [`controllers.classical`][]
  (default gains from ``controllers/gains.yaml``, written by ``scripts/tune_gains.py``);
* aliases ([`ALIASES`][]): another name for the same policy, never a second leaderboard row;
* providers loaded on first use: this project's shipped RL models ([`policies.catalog.shipped_entries`][]) and
  every entry point of the group [`ENTRY_POINT_GROUP`][] that an installed package declares
  (``name = "pkg.module:ClassOrFactory"``, imported only when that policy is built);
* specs resolved on demand ([`resolve`][]): ``ALGO:PATH`` (a trained model),
  ``package.module:Name`` (a controller class or factory in the user's own module), a plug-in with
  options ``SPEC(key=value, ...)`` ([`parse_options`][]: Python literals only, never evaluated) and
  ``formation:NAME`` (the l–ψ formation law of [`controllers.formation`][] over the wheel controller
  NAME, itself any of the above; one member per member of NAME).

A factory is called as ``factory(context, **options)``; a class is a factory.  A policy is built here
once from its name and handed down as an object: a trained model's residual base and driver are built by
this registry too (``partners``), and ``allow_unverified`` is an argument of [`make`][], not a setting.
What it returns must satisfy [`controllers.base.Controller`][].  A plug-in (an entry point or a ``module:Name``
spec) is built and called through [`controllers.plugins`][]: timed, never from the standard library;
an entry point whose name is not a plain name ([`PLUGIN_NAME`][]) is refused when the registry loads.
Where a name becomes a path (the figure folders), [`folder_name`][] makes it one safe component.
"""

from __future__ import annotations

import ast
import contextlib
import difflib
import functools
import hashlib
import importlib
import re
import sys
from collections.abc import Callable, Sequence
from importlib import metadata
from typing import Any

from agents.algorithms import ALGORITHMS
from common.kinds import is_learned
from controllers import plugins
from controllers.base import ControlContext, Controller
from controllers.classical import ALIASES, FORMATION_PREFIX, VELOCITY_PREFIX, canonical, formation_of
from controllers.classical import CLASSES as _CLASSES
from controllers.classical import information as classical_information
from controllers.classical import make as make_classical
from controllers.classical import tuning as classical_tuning
from policies import catalog

ENTRY_POINT_GROUP = "leader_follower.controllers"

#: What this project registers when the registry is first used: functions returning [`policies.catalog.Entry`][].
_PROVIDERS: tuple[Callable[[], list[catalog.Entry]], ...] = (catalog.shipped_entries,)

_FACTORIES: dict[str, Callable[..., Controller]] = {}
_INFO: dict[str, dict[str, Any]] = {}
_REFUSED: dict[str, str] = {}
"""Entry points refused when the registry loaded: name -> why (what [`resolve`][] answers for them)."""
_loaded = False

#: What an entry point may be called: it becomes a ``--policy`` name, a table row and a folder name.
PLUGIN_NAME = re.compile(r"[A-Za-z0-9][A-Za-z0-9_.+-]{0,99}")

_MODULE_SPEC = re.compile(r"[A-Za-z_][\w]*(\.[A-Za-z_]\w*)*:[A-Za-z_]\w*(\.[A-Za-z_]\w*)*")

#: A plug-in with options: ``SPEC(key=value, ...)``, SPEC a ``module:Name`` or an entry point's name.
_WITH_OPTIONS = re.compile(r"(?P<base>[^()\s]+)\((?P<options>.*)\)", re.DOTALL)


def _load_providers() -> None:
    global _loaded
    if _loaded:
        return
    _loaded = True
    for provider in _PROVIDERS:
        for entry in provider():
            register(*entry, partners=True)
    for name, why in catalog.withdrawn().items():  # shipped models kept at step 0: say why, not "unknown"
        _REFUSED.setdefault(name, why)
    for ep in metadata.entry_points(group=ENTRY_POINT_GROUP):
        if ep.name in _CLASSES or ep.name in _FACTORIES or ep.name in ALIASES:
            continue
        if not PLUGIN_NAME.fullmatch(ep.name) or ".." in ep.name:
            _REFUSED[ep.name] = (f"entry point {ep.name!r} = {ep.value!r} ({ENTRY_POINT_GROUP}) refused: a policy "
                                 f"name is letters, digits and _.+- (at most 100, no '..')")
            print(f"leader_follower: {_REFUSED[ep.name]}", file=sys.stderr)
            continue
        register(ep.name, _lazy(ep.name, ep.value, ep.load), kind=f"plugin ({ep.value.split(':')[0]})",
                 plugin=True)


def _lazy(name: str, where: str, load: Callable[[], Any]) -> Callable[..., Controller]:
    def factory(context: ControlContext | None = None, **options: Any) -> Controller:
        module, _, attr = where.partition(":")
        plugins.refuse_standard_library(name, module=module.strip(), attr=attr.strip() or None)
        if _out_of_process():
            return _start(name, functools.partial(_load_entry_point, name, where, load), context, **options)
        try:
            with plugins.deadline(f"policy {name!r}: loading {where}"):
                obj = load()
        except Exception as err:  # noqa: BLE001 - a broken plug-in is a one-line error when it is used
            raise ValueError(f"policy {name!r}: cannot load {where} ({type(err).__name__}: {err})") from None
        return construct(name, obj, context, **options)
    return factory


def _out_of_process() -> bool:
    """Whether plug-ins run in worker processes here ([`controllers.plugin_process`][]; not where there is no fork)."""
    from controllers import plugin_process

    return plugin_process.available()


def _start(name: str, load: Callable[[], Any], context: ControlContext | None, **options: Any) -> Controller:
    """Plug-in ``name`` built in its own worker process from what ``load()`` returns there."""
    from controllers import plugin_process

    return plugin_process.start(name, load, context if context is not None else ControlContext(),  # type: ignore
                                options)


def _load_entry_point(name: str, where: str, load: Callable[[], Any]) -> Any:
    """``load()`` of an entry point (in the plug-in's process); its failure as the one-line ``ValueError``."""
    try:
        return load()
    except BaseException as err:  # noqa: BLE001 - a broken plug-in (even one that exits) is a one-line error
        raise ValueError(f"policy {name!r}: cannot load {where} ({type(err).__name__}: {err})") from None


def _import_attr(spec: str, in_run: bool = False) -> Any:
    """The object ``module:attr`` names, imported; ``ValueError`` naming it otherwise.

    In the plug-in's own process (default) any failure of the import is the user's one-line error; in the
    run's process (``in_run``) the import runs under the plug-in deadline, and only ``Exception`` is caught, so
    that the deadline's own error and an interrupt reach the run.
    """
    module_name, _, attr = spec.partition(":")
    caught: type[BaseException] = Exception if in_run else BaseException
    guard = plugins.deadline(f"policy {spec!r}: importing {module_name}") if in_run else contextlib.nullcontext()
    try:
        with guard:
            obj: Any = importlib.import_module(module_name)
    except caught as err:  # noqa: BLE001 - the user's module failing to import is their one-line error
        raise ValueError(f"policy {spec!r}: cannot import {module_name} ({type(err).__name__}: {err})") from None
    for part in attr.split("."):
        if not hasattr(obj, part):
            raise ValueError(f"policy {spec!r}: {module_name} has no attribute {attr!r}")
        obj = getattr(obj, part)
    return obj


def construct(name: str, obj: Any, context: ControlContext | None, **options: Any) -> Controller:
    """Build plug-in ``name`` from a class or factory ``obj``, in its own process ([`controllers.plugin_process`][]).

    ``ValueError`` naming it if ``obj`` is not callable or comes from the standard library, if building
    it raises (or takes longer than [`controllers.plugins.TIMEOUT_S`][]), or if what it builds is not a
    [`Controller`][].  Where there is no ``fork`` it is built here, behind [`controllers.plugins.Guarded`][].
    """
    if not callable(obj):
        raise ValueError(f"policy {name!r}: {obj!r} is neither a class nor a factory")
    plugins.refuse_standard_library(name, obj)
    if _out_of_process():
        return _start(name, functools.partial(_given, obj), context, **options)
    policy = plugins.build(name, obj, context if context is not None else ControlContext(), **options)
    missing = [m for m in ("name", "uses_ground_truth", "estimate", "reset", "act") if not hasattr(policy, m)]
    if missing:
        raise ValueError(f"policy {name!r}: {type(policy).__name__} lacks {missing} of the Controller Protocol "
                         f"(controllers/base.py)")
    return plugins.Guarded(name, policy)  # type: ignore[return-value]


def register(name: str, factory: Callable[..., Controller], kind: str = "RL", training: str = "",
             members: Sequence[str] = (), member_of: str | None = None, task: str = "wheel_speed",
             plugin: bool = False, partners: bool = False) -> None:
    """Add a policy factory ``factory(context, **options)``, with its kind and training budget.

    A learned policy trained with several seeds is one row of the tables: it is registered with
    ``members`` (the names of its per-seed models, each registered with ``member_of`` this name),
    and evaluation runs every member on every episode ([`members`][]).  ``task`` is what it
    was made for: ``wheel_speed`` (a wheel controller, which ``formation:NAME`` can put under the
    formation law) or ``formation`` (it observes the formation itself).  ``plugin``: it runs the user's
    code ([`is_plugin`][]).  ``partners``: it builds other policies by name (a model's residual base and
    driver, the formation law's wheel controller) or loads model files, and is called as
    ``factory(context, partners=build, allow_unverified=..., **options)``, ``build(name, context)`` being
    [`make`][] with the same ``allow_unverified``.
    """
    if name in _CLASSES or name in _FACTORIES or name in ALIASES:
        raise ValueError(f"policy {name!r} is already registered")
    _FACTORIES[name] = factory
    _INFO[name] = {"kind": kind, "training": training, "members": list(members), "member_of": member_of,
                   "task": task, "plugin": plugin, "partners": partners}


def is_plugin(name: str) -> bool:
    """True if policy ``name`` runs code this project did not write (a plug-in, or the formation law over one)."""
    _load_providers()
    return bool(_INFO.get(canonical(name), {}).get("plugin"))


def task(name: str) -> str:
    """What policy ``name`` was made for: ``wheel_speed`` (controller classes, wheel-task models) or ``formation``."""
    _load_providers()
    return str(_INFO.get(canonical(name), {}).get("task", "wheel_speed"))


def formation_policies() -> list[str]:
    """The rows of ``formation:all``: the law over every wheel controller, then the formation-trained models."""
    _load_providers()
    names = available(aliases=False)
    composed = (FORMATION_PREFIX + ":", VELOCITY_PREFIX + ":")
    wheel = [n for n in names if task(n) == "wheel_speed"]
    trained = [n for n in names if task(n) == "formation" and not n.startswith(composed)]
    return [resolve(f"{FORMATION_PREFIX}:{n}") for n in wheel] + trained


def members(name: str) -> list[str]:
    """The per-seed models evaluated for policy ``name`` (the policy itself when it has one model)."""
    _load_providers()
    return list(_INFO.get(canonical(name), {}).get("members") or [canonical(name)])


def unregister(name: str) -> None:
    """Remove a policy added by [`register`][] (tests, interactive sessions)."""
    _FACTORIES.pop(name, None)
    _INFO.pop(name, None)


#: A policy name that is its own folder (``:`` written ``_``): lower case, so no two share one on a case-blind disk.
_PLAIN_FOLDER = re.compile(r"[a-z0-9][a-z0-9.+@:-]{0,99}")


def folder_name(name: str) -> str:
    """One safe path component for policy ``name`` (its figure folder), a different one for every name.

    A plain name (lower-case letters, digits, ``.+@-`` and ``:``, at most 100 characters, not ending in
    ``.``) is its own folder with ``:`` written ``_`` (``formation:neurorobust`` -> ``formation_neurorobust``).
    Any other name (a path of ``ALGO:PATH``, an entry point with ``_`` or capitals) is ``_``, then up to
    60 of its characters with every run outside ``A-Za-z0-9+@-`` written ``_``, then ``-`` and 12 hex
    digits of its sha256: it starts with ``_``, which no plain name's folder does, and is never ``..``.
    """
    if _PLAIN_FOLDER.fullmatch(name) and not name.endswith("."):
        return name.replace(":", "_")
    readable = re.sub(r"[^A-Za-z0-9+@-]+", "_", name)[:60]
    return f"_{readable}-{hashlib.sha256(name.encode()).hexdigest()[:12]}"


def kind(name: str) -> str:
    """What a policy is, for the tables: oracle (ground truth), neuro-robust, classical, RL or plug-in."""
    _load_providers()
    name = canonical(name)
    if name == "oracle":
        return "oracle (ground truth)"
    if name in _CLASSES and _CLASSES[name].ablation:
        family = "neuro-robust" if name.startswith("neurorobust") else "classical"
        return f"{family} (ablation: {_CLASSES[name].ablation})"
    if name.startswith("neurorobust") and name in _CLASSES:
        return "neuro-robust"
    if name in _CLASSES:
        return "classical"
    return _INFO.get(name, {}).get("kind", "RL")


def training_budget(name: str) -> str:
    """The training budget of a learned policy ('' for model-based ones)."""
    _load_providers()
    return _INFO.get(canonical(name), {}).get("training", "")


def information(name: str) -> str:
    """What policy ``name`` knows of the plant, for the tables' information column ('' when not known).

    A model-based controller's tier ([`controllers.base.INFORMATION_TIERS`][]: nominal model, identified
    online, ground truth); a learned policy's is ``learned (training family)``; ``formation:NAME`` its
    wheel controller's.
    """
    _load_providers()
    name = canonical(name)
    prefix, sep, wheel = name.partition(":")
    if sep and prefix in (FORMATION_PREFIX, VELOCITY_PREFIX):
        return information(wheel)
    if name in _CLASSES:
        return classical_information(name)
    return "learned (training family)" if is_learned(_INFO.get(name, {}).get("kind", "")) else ""


def tuning(name: str) -> str:
    """How policy ``name`` was tuned or trained (data, trials or budget), for the tables' tuning column.

    A model-based controller's gains ([`controllers.classical.tuning`][]); a learned policy's training
    budget on the training family; ``formation:NAME`` its wheel controller's; '' when not known.
    """
    _load_providers()
    name = canonical(name)
    prefix, sep, wheel = name.partition(":")
    if sep and prefix in (FORMATION_PREFIX, VELOCITY_PREFIX):
        return tuning(wheel)
    if name in _CLASSES:
        return classical_tuning(name)
    budget = training_budget(name)
    return f"training family, {budget}" if budget else ""


def available(aliases: bool = True) -> list[str]:
    """Every registered policy name (with aliases and per-seed members unless ``aliases=False``: one per row)."""
    _load_providers()
    factories = [f for f in _FACTORIES if aliases or not _INFO.get(f, {}).get("member_of")]
    return sorted([*_CLASSES, *factories, *(ALIASES if aliases else ())])


def unknown(name: str) -> str:
    """The one line for a policy name that is not registered: the closest names first, then every name."""
    names = available()
    close = difflib.get_close_matches(name, names, n=3, cutoff=0.6)
    hint = f"; did you mean {' or '.join(close)}?" if close else ""
    return f"unknown policy {name!r}{hint} (available: {', '.join(names)})"


def resolve(spec: str) -> str:
    """The registry name of ``spec``, registering ``ALGO:PATH``, ``module:Name`` and ``SPEC(k=v)`` on first use."""
    return _resolve(spec)


def _resolve(spec: str, check: bool = True) -> str:
    """[`resolve`][]; ``check=False`` registers a ``module:Name`` without building it once."""
    _load_providers()
    if spec in _CLASSES or spec in _FACTORIES or spec in ALIASES:
        return spec
    if spec in _REFUSED:
        raise ValueError(f"policy {spec!r}: {_REFUSED[spec]}")

    prefix, sep, rest = spec.partition(":")
    if sep and prefix in (FORMATION_PREFIX, VELOCITY_PREFIX):
        spec = canonical(spec)  # formation:ALIAS is the law over the alias's target: one row
        if spec not in _FACTORIES:
            _register_formation(spec, spec.partition(":")[2], law=prefix == FORMATION_PREFIX)
        return spec
    if sep and prefix in ALGORITHMS:
        if spec not in _FACTORIES:
            for entry in catalog.path_entries(spec):
                register(*entry, partners=True)
        return spec
    with_options = parse_options(spec) if "(" in spec or ")" in spec else None
    if with_options is not None:
        return _register_with_options(spec, *with_options)
    if sep and _MODULE_SPEC.fullmatch(spec):
        _register_module_spec(spec, check)
        return spec
    if sep:
        raise ValueError(f"policy {spec!r}: expected ALGO:PATH (ALGO one of {', '.join(ALGORITHMS)}) or "
                         f"package.module:ClassName")
    raise ValueError(unknown(spec))


def _register_formation(spec: str, wheel: str, law: bool = True) -> None:
    if wheel.startswith((FORMATION_PREFIX + ":", VELOCITY_PREFIX + ":")):
        raise ValueError(f"policy {spec!r}: the formation law goes over a wheel controller, not another formation law")
    wheel = canonical(resolve(wheel))
    if task(wheel) == "formation":
        raise ValueError(f"policy {spec!r}: {wheel} was trained for the formation task; it is not a wheel controller")

    def factory(name: str, inner: str) -> Callable[..., Controller]:
        def build(context: ControlContext | None = None, *, partners: Callable[..., Controller] = make,
                  allow_unverified: bool = False, **options: Any) -> Controller:
            return formation_of(name, inner, partners, context, law=law, **options)
        return build

    label = f"{kind(wheel)} under the l–ψ law" if law else f"{kind(wheel)} tracking a commanded velocity"
    prefix = FORMATION_PREFIX if law else VELOCITY_PREFIX
    parts = members(wheel)
    names = [f"{prefix}:{m}" for m in parts] if parts != [wheel] else []
    plugin = is_plugin(wheel)
    for name, part in zip(names, parts, strict=False):
        if name not in _FACTORIES:
            register(name, factory(name, part), kind=label, training=training_budget(wheel), member_of=spec,
                     task="formation", plugin=plugin, partners=True)
    register(spec, factory(spec, wheel), kind=label, training=training_budget(wheel), members=names, task="formation",
             plugin=plugin, partners=True)


def _given(obj: Any) -> Any:
    return obj


def _register_module_spec(spec: str, check: bool = True) -> None:
    """Register ``module:Name``; ``check``: build it once now (not when options follow: it may need them)."""
    module_name = spec.partition(":")[0]
    plugins.refuse_standard_library(spec, module=module_name)  # before importing: `antigravity` opens a browser
    if _out_of_process():  # imported in the plug-in's own process, never in the run's
        load = functools.partial(_import_attr, spec)
        label = None
        if check:
            built = _start(spec, load, None)  # fail now, not in the middle of a run
            label = getattr(built, "name", None)
            built.close()  # type: ignore[attr-defined]
        kind = f"user ({label})" if isinstance(label, str) and label and label != spec else "user"
        register(spec, functools.partial(_start, spec, load), kind=kind, training="", plugin=True)
        return
    obj = _import_attr(spec, in_run=True)
    policy = construct(spec, obj, None)  # fail now, not in the middle of a run
    label = getattr(policy, "name", None)
    kind = f"user ({label})" if isinstance(label, str) and label and label != spec else "user"
    register(spec, functools.partial(construct, spec, obj), kind=kind, training="", plugin=True)


def parse_options(spec: str) -> tuple[str, dict[str, Any]] | None:
    """``SPEC(key=value, ...)`` -> (SPEC, options); None if ``spec`` has no parentheses.

    Each value is a Python literal (a number, string, bool, None, or a list/tuple/dict of them) read by
    `ast.literal_eval`: nothing is evaluated, imported or called.  ``ValueError`` naming the spec
    for anything else (a positional argument, a name, a call, a repeated key).
    """
    match = _WITH_OPTIONS.fullmatch(spec.strip())
    if match is None:
        if "(" in spec or ")" in spec:
            raise ValueError(f"policy {spec!r}: options are written SPEC(key=value, ...), e.g. "
                             f"my_module:MyController(k=2.0)")
        return None
    base, text = match["base"], match["options"]
    try:
        call = ast.parse(f"f({text})", mode="eval").body
    except SyntaxError:
        raise ValueError(f"policy {spec!r}: cannot read the options ({text!r}); write key=value, ...") from None
    if not isinstance(call, ast.Call) or call.args:
        raise ValueError(f"policy {spec!r}: options are key=value pairs, not positional arguments")
    options: dict[str, Any] = {}
    for keyword in call.keywords:
        if keyword.arg is None:
            raise ValueError(f"policy {spec!r}: options are key=value pairs, not **mappings")
        if keyword.arg in options:
            raise ValueError(f"policy {spec!r}: option {keyword.arg!r} given twice")
        try:
            options[keyword.arg] = ast.literal_eval(keyword.value)
        except (ValueError, TypeError, SyntaxError, MemoryError, RecursionError):
            raise ValueError(f"policy {spec!r}: option {keyword.arg}={ast.unparse(keyword.value)} is not a Python "
                             f"literal (a number, string, True/False/None, or a list/tuple/dict of them)") from None
    return base, options


def builder(name: str) -> Callable[[ControlContext], Controller]:
    """``build(context)``: policy ``name`` built by [`make`][] for ``context`` (what a check or a worker calls)."""
    return functools.partial(make, name)


def _register_with_options(spec: str, base: str, options: dict[str, Any]) -> str:
    """Register plug-in ``base`` built with ``options`` as the policy ``base(key=value, ...)``; returns that name."""
    base = canonical(_resolve(base, check=False))  # built below with its options, never without them
    if not is_plugin(base) or base.startswith((FORMATION_PREFIX + ":", VELOCITY_PREFIX + ":")):
        raise ValueError(f"policy {spec!r}: options in parentheses are for a plug-in (module:Class or an entry "
                         f"point); {base!r} is not one")
    name = f"{base}({', '.join(f'{k}={v!r}' for k, v in options.items())})"
    if name not in _FACTORIES:
        def factory(context: ControlContext | None = None, **more: Any) -> Controller:
            return make(base, context, **{**options, **more})

        try:
            built = factory(None)  # a wrong option is a one-line error now, not in the middle of a run
        except ValueError as err:
            why = str(err).split(": ", 1)[-1] if str(err).startswith("policy ") else str(err)
            raise ValueError(f"policy {spec!r}: {why}") from None
        label = getattr(built, "name", None)
        getattr(built, "close", lambda: None)()  # its worker process, if it has one
        if kind(base) == "user" and isinstance(label, str) and label and label != base:
            _INFO[base]["kind"] = f"user ({label})"  # a module:Name first built here, with its options
        register(name, factory, kind=kind(base), training="", plugin=True)
    return name


def make(name: str, context: ControlContext | None = None, *, allow_unverified: bool = False,
         **options: Any) -> Controller:
    """Build policy ``name`` (a [`resolve`][] spec is registered first); unknown names and options: ``ValueError``.

    ``allow_unverified`` (``lf-evaluate --allow-unverified-models``): a trained model, or one this policy is
    made of, loads files whose sha256 is missing or differs.  The controllers a model acts with (its
    residual's base, its driver) are built here too, by name.
    """
    _load_providers()
    name = canonical(name)
    if name not in _CLASSES and name not in _FACTORIES and (":" in name or "(" in name):
        name = resolve(name)
    if name in _CLASSES:
        return make_classical(name, context, **options)
    if name in _FACTORIES and _INFO[name].get("partners"):
        partners = functools.partial(make, allow_unverified=allow_unverified)
        return _FACTORIES[name](context, partners=partners, allow_unverified=allow_unverified, **options)
    if name in _FACTORIES:
        return _FACTORIES[name](context, **options)
    raise ValueError(unknown(name))
