"""A structural URScript checker for the tests: no offline URScript parser exists.

It re-reads a program and reports every problem it finds: not exactly one ``def ... end``,
anything after it (a trailing call), unbalanced blocks, an unknown function or identifier,
a pose without exactly six numbers, a non-finite number, a bad string, and movel/movej
speeds and accelerations above given caps.
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass

#: The functions a program of ours may call.
KNOWN_FUNCTIONS = frozenset({
    "movel", "movej", "movep", "set_tcp", "set_target_payload", "set_digital_out",
    "set_standard_digital_out", "set_tool_digital_out", "sleep", "sync", "textmsg", "popup",
    "socket_open", "socket_send_string", "socket_send_line", "socket_close", "p",
})
KEYWORDS = frozenset({"def", "end", "if", "elif", "else", "while", "thread", "not", "and",
                      "or", "True", "False", "halt", "return", "a", "v", "t", "r"})
_BLOCK_OPENERS = ("def", "if", "while", "thread")

_TOKEN = re.compile(r"""
    (?P<ws>[ \t]+)
  | (?P<string>"[A-Za-z0-9 .,:;_=+\-]*")  # plain text only: no quotes, escapes, newlines
  | (?P<number>\d+(?:\.\d+)?(?:[eE][+-]?\d+)?)
  | (?P<name>[A-Za-z_][A-Za-z0-9_]*)
  | (?P<op>==|!=|<=|>=|[()\[\],:=+\-*/<>%])
""", re.VERBOSE)


@dataclass(frozen=True)
class Token:
    kind: str
    text: str


def tokenize(line: str) -> list[Token] | str:
    """Return the tokens of one line (comments removed), or why it cannot be tokenised."""
    out: list[Token] = []
    pos = 0
    while pos < len(line):
        if line[pos] == "#":
            break
        m = _TOKEN.match(line, pos)
        if m is None:
            return f"unexpected character {line[pos]!r} at column {pos}"
        kind = m.lastgroup or ""
        if kind != "ws":
            out.append(Token(kind, m.group()))
        pos = m.end()
    return out


def _check_pose(tokens: list[Token], start: int, where: str, problems: list[str]) -> int:
    """Check ``p[ n, n, n, n, n, n ]`` from ``tokens[start]`` (``p``); return the next index."""
    k = start + 2
    values: list[float] = []
    while k < len(tokens) and tokens[k].text != "]":
        sign = 1.0
        if tokens[k].text == "-":
            sign, k = -1.0, k + 1
        if k >= len(tokens) or tokens[k].kind != "number":
            problems.append(f"{where}: pose element is not a number literal")
            return k + 1
        value = sign * float(tokens[k].text)
        if not math.isfinite(value):
            problems.append(f"{where}: non-finite number {tokens[k].text} in a pose")
        values.append(value)
        k += 1
        if k < len(tokens) and tokens[k].text == ",":
            k += 1
    if k >= len(tokens):
        problems.append(f"{where}: pose not closed")
    if len(values) != 6:
        problems.append(f"{where}: pose with {len(values)} numbers, expected 6")
    return k + 1


def _check_call_speeds(line: str, where: str, caps: dict[str, tuple[float, float]],
                       problems: list[str]) -> None:
    m = re.match(r"(movel|movej)\(", line)
    if m is None or m.group(1) not in caps:
        return
    a_cap, v_cap = caps[m.group(1)]
    for key, cap in (("a", a_cap), ("v", v_cap)):
        found = re.search(rf"\b{key}=(-?[0-9.eE+]+)", line)
        if found is None:
            problems.append(f"{where}: {m.group(1)} without {key}=")
        elif not 0 < float(found.group(1)) <= cap:
            problems.append(f"{where}: {m.group(1)} {key}={found.group(1)} not in (0, {cap}]")


def check_script(text: str, caps: dict[str, tuple[float, float]] | None = None) -> list[str]:
    """Return the problems found in a URScript program (empty when it looks sound).

    Args:
        caps: per motion function (``movel``, ``movej``), the (acceleration, speed) limits
            in SI units its ``a=`` and ``v=`` must respect.
    """
    problems: list[str] = []
    stack: list[str] = []
    n_defs = 0
    closed = False
    defined: set[str] = set()
    variables: set[str] = set()
    for lineno, raw in enumerate(text.splitlines(), start=1):
        where = f"line {lineno}"
        toks = tokenize(raw)
        if isinstance(toks, str):
            problems.append(f"{where}: {toks}")
            continue
        if not toks:
            continue
        if closed:
            problems.append(f"{where}: statement after the program's end: {raw.strip()!r}")
            continue
        head = toks[0].text
        if head in ("def", "thread"):
            if len(toks) < 5 or toks[1].kind != "name" or [t.text for t in toks[2:]] != \
                    ["(", ")", ":"]:
                problems.append(f"{where}: malformed {head}: {raw.strip()!r}")
            else:
                defined.add(toks[1].text)
            if head == "def":
                n_defs += 1
                if stack:
                    problems.append(f"{where}: nested def")
            stack.append(head)
        elif head in ("if", "while"):
            if toks[-1].text != ":":
                problems.append(f"{where}: {head} without ':'")
            stack.append(head)
        elif head in ("elif", "else"):
            if not stack or stack[-1] != "if":
                problems.append(f"{where}: {head} outside an if block")
        elif head == "end":
            if len(toks) != 1:
                problems.append(f"{where}: 'end' followed by something")
            if not stack:
                problems.append(f"{where}: 'end' without an open block")
            else:
                stack.pop()
                closed = not stack
            continue
        elif not stack:
            problems.append(f"{where}: statement outside def: {raw.strip()!r}")
        if len(toks) > 2 and toks[0].kind == "name" and toks[1].text == "=":
            variables.add(toks[0].text)
        depth = 0
        k = 0
        while k < len(toks):
            t = toks[k]
            nxt = toks[k + 1].text if k + 1 < len(toks) else ""
            if t.kind == "number" and not math.isfinite(float(t.text)):
                problems.append(f"{where}: non-finite number {t.text}")
            if t.kind == "name":
                if t.text == "p" and nxt == "[":
                    k = _check_pose(toks, k, where, problems)
                    continue
                if nxt == "(":
                    if t.text not in KNOWN_FUNCTIONS and t.text not in defined:
                        problems.append(f"{where}: unknown function {t.text!r}")
                elif t.text not in KEYWORDS and t.text not in variables \
                        and t.text not in defined:
                    problems.append(f"{where}: unknown identifier {t.text!r}")
            if t.text in ("(", "["):
                depth += 1
            elif t.text in (")", "]"):
                depth -= 1
                if depth < 0:
                    problems.append(f"{where}: unbalanced brackets")
            k += 1
        if depth != 0:
            problems.append(f"{where}: unbalanced brackets")
        if caps:
            _check_call_speeds(raw.strip(), where, caps, problems)
    if n_defs != 1:
        problems.append(f"expected exactly one def, found {n_defs}")
    if stack:
        problems.append(f"unclosed blocks at the end: {stack!r}")
    return problems
