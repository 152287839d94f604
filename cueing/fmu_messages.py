"""Problems found inside an FMU, told to the user in the words of the scenario file.

An FMU reports a bad parameter through its FMI status and its log (``"Cueing: parameter
algorithm: got 'washout', expected one of [...]"``, category ``logParameterError``); the
master (:mod:`cueing.cosim`) turns the failed call into a :class:`~cueing.cosim.CosimError`
that carries those messages. Here they become the message a user acts on: the scenario
file, its table and key, what was given and what is expected,

    scenarios/x.toml: [cueing] algorithm: got 'washout', expected one of [...]

with numbers as numbers (``0.2``, not ``np.float64(0.19999999999999996)``). Unknown keys are
caught before any FMU is instantiated, with the closest parameter names (:mod:`difflib`).

Strings only: no FMI import (the library layer rule).
"""

from __future__ import annotations

import difflib
import re
from collections.abc import Iterable, Mapping
from pathlib import Path
from typing import Any

__all__ = [
    "PARAMETER_ERROR_CATEGORY",
    "closest",
    "plain_numbers",
    "scenario_key",
    "unknown_parameter_message",
]

#: Log category of our FMUs' parameter errors (``fmu_src/fmu_common.py``).
PARAMETER_ERROR_CATEGORY = "logParameterError"

#: FMU instance -> its scenario table; ``hexapod.*`` parameters come from ``[hexapod]``.
_TABLE_OF = {"Vehicle": "vehicle", "Cueing": "cueing", "Hexapod": "hexapod", "Platform": "platform"}

_NUMPY_SCALAR = re.compile(r"np\.(?:float|int|uint|bool_?)\d*\(([^()]*)\)")


def plain_numbers(text: str) -> str:
    """``np.float64(0.19999999999999996)`` -> ``0.2`` (12 significant digits), also for
    numpy integer and boolean reprs."""

    def plain(match: re.Match[str]) -> str:
        inner = match.group(1)
        try:
            return f"{float(inner):.12g}" if "." in inner or "e" in inner else inner
        except ValueError:
            return inner

    return _NUMPY_SCALAR.sub(plain, text)


def _edit_distance(a: str, b: str) -> int:
    """Optimal-string-alignment distance: insertions, deletions, substitutions and
    transpositions of adjacent characters (a typo's usual forms) count 1 each."""
    d = [[0] * (len(b) + 1) for _ in range(len(a) + 1)]
    for i in range(len(a) + 1):
        d[i][0] = i
    for j in range(len(b) + 1):
        d[0][j] = j
    for i in range(1, len(a) + 1):
        for j in range(1, len(b) + 1):
            cost = 0 if a[i - 1] == b[j - 1] else 1
            d[i][j] = min(d[i - 1][j] + 1, d[i][j - 1] + 1, d[i - 1][j - 1] + cost)
            if i > 1 and j > 1 and a[i - 1] == b[j - 2] and a[i - 2] == b[j - 1]:
                d[i][j] = min(d[i][j], d[i - 2][j - 2] + 1)
    return d[len(a)][len(b)]


def closest(name: str, candidates: Iterable[str], n: int = 3) -> list[str]:
    """The up to ``n`` candidates nearest to ``name``: those at the smallest edit distance,
    if it is at most a third of the name's length (``surge_gian`` -> ``surge_gain`` only,
    not its neighbours ``surge_zeta``; ``washout`` -> nothing among the algorithms).
    Ties in alphabetical order; difflib's ratio decides between equal distances."""
    scored = sorted(
        (_edit_distance(name, c), -difflib.SequenceMatcher(None, name, c).ratio(), c)
        for c in set(candidates)
    )
    if not scored or scored[0][0] > max(1, len(name) // 3):
        return []
    return [c for dist, _, c in scored[:n] if dist == scored[0][0]]


def scenario_key(instance: str, parameter: str) -> str:
    """``[table] key`` of an FMU parameter in a scenario file."""
    if parameter.startswith("hexapod.") and instance in ("Cueing", "Hexapod", "Platform"):
        return f"[hexapod] {parameter.removeprefix('hexapod.')}"
    return f"[{_TABLE_OF.get(instance, instance.lower())}] {parameter}"


def unknown_parameter_message(instance: str, parameter: str, known: Iterable[str]) -> str:
    """``[table] key: unknown parameter of the X FMU; did you mean ...`` (closest names)."""
    names = sorted(known)
    near = closest(parameter, names)
    if parameter.startswith("hexapod."):
        near = [n for n in near if n.startswith("hexapod.")]
    hint = (
        "did you mean " + " or ".join(repr(scenario_key(instance, n).split("] ")[1]) for n in near)
        if near
        else f"its {len(names)} parameters are listed in docs/ and the FMU's modelDescription"
    )
    return f"{scenario_key(instance, parameter)}: unknown parameter of the {instance} FMU; {hint}"


_PARAMETER_MESSAGE = re.compile(
    r"^(?:(?P<inst>[^:\s]+): )?parameter (?P<name>[\w.\[\]]+): (?P<rest>.*)$", re.S
)


def parameter_problem(
    instance: str, messages: Iterable[tuple[str, str]], path: Path | str | None
) -> str | None:
    """The user's message for an FMU's parameter error, from the (category, message) pairs
    it logged during the failed call; None if none of them is a parameter error."""
    for category, message in messages:
        if category != PARAMETER_ERROR_CATEGORY:
            continue
        text = plain_numbers(message.strip())
        match = _PARAMETER_MESSAGE.match(text)
        if match is None:
            where = f"[{_TABLE_OF.get(instance, instance.lower())}]"
            body = text.split(": ", 1)[-1]
        else:
            where, body = scenario_key(instance, match["name"]), match["rest"]
        return f"{path}: {where}: {body}" if path else f"{where}: {body}"
    return None


def check_parameter_names(
    parameters: Mapping[str, Mapping[str, Any]],
    known: Mapping[str, Iterable[str]],
    path: Path | str | None,
) -> str | None:
    """The message for the first scenario key that is not a parameter of its FMU, or None.

    ``parameters``: FMU instance -> {parameter: value} (as :class:`cueing.scenario.Scenario`
    holds them); ``known``: FMU instance -> its parameter names (modelDescription)."""
    for instance, values in parameters.items():
        names = set(known.get(instance, ()))
        for name in values:
            if name not in names:
                text = unknown_parameter_message(instance, name, names)
                return f"{path}: {text}" if path else text
    return None
