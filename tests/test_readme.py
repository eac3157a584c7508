"""The README and docs as a user meets them: short, commands first, every command a real entry point whose
arguments its parser accepts, the Python example running as written."""

from __future__ import annotations

import contextlib
import importlib.util
import io
import re
import shlex
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
README = ROOT / "README.md"
DOCS = [README, *sorted((ROOT / "docs").glob("*.md"))]
MAX_README_BYTES = 12_000
TOOLS = {"sha256sum", "pip", "ray", "torchrun"}  # system tools and the dependencies' tools a doc may name


def _blocks(path: Path, lang: str) -> list[str]:
    return re.findall(rf"```{lang}\n(.*?)```", path.read_text(), flags=re.S)


def _commands(path: Path, inline: bool = False) -> list[list[str]]:
    """The shell commands of a file's bash blocks (continuation lines joined, comments dropped), or with
    ``inline`` the commands quoted in its text (`python ...`, `ecflow ...`)."""
    if inline:
        spans = re.findall(r"`((?:\.venv/bin/)?(?:python|ecflow) [^`]+)`", path.read_text())
        return [shlex.split(span.replace("\n", " ")) for span in spans]
    out = []
    for block in _blocks(path, "bash"):
        for line in block.replace("\\\n", " ").splitlines():
            line = line.split(" #", 1)[0].strip()
            if line and not line.startswith("#"):
                out.append(shlex.split(line))
    return out


def _entry(argv: list[str]) -> tuple[str, list[str]]:
    """(what runs, its arguments) for ``ecflow ...``, ``python -m M ...``, ``python F.py ...``, ``bash F``."""
    exe, rest = Path(argv[0]).name, argv[1:]
    if exe == "python" and rest[:1] == ["-m"]:
        return f"module:{rest[1]}", rest[2:]
    if exe in ("python", "bash"):
        return f"file:{rest[0]}", rest[1:]
    return f"tool:{exe}", rest


def _parse(parser, args: list[str]) -> None:
    with contextlib.redirect_stderr(io.StringIO()) as err:
        try:
            parser.parse_args(args)
        except SystemExit as exc:
            assert exc.code == 0, f"arguments refused: {args}: {err.getvalue()}"


def _check_ecflow(args: list[str], complete: bool) -> None:
    """``ecflow`` with ``args``: a complete command must parse; a mention must name a real sub-command."""
    from ecflow_opt.cli.data import build_parser as data_parser
    from ecflow_opt.cli.main import build_parser
    from ecflow_opt.eval.metaworld import build_parser as metaworld_parser

    if not complete:
        commands = build_parser()._subparsers._group_actions[0].choices
        data_commands = data_parser()._subparsers._group_actions[0].choices
        assert args[0] in commands, f"ecflow has no command {args[0]!r}"
        if args[0] == "data" and len(args) > 1 and not args[1].startswith("-") and args[1] != "...":
            assert args[1] in data_commands, f"ecflow data has no command {args[1]!r}"
    elif args[:1] == ["data"]:
        _parse(data_parser(), args[1:])
    elif args[:1] == ["metaworld"]:
        _parse(metaworld_parser(), args[1:])
    else:
        _parse(build_parser(), args)


def test_readme_is_a_front_page():
    text = README.read_text()
    assert len(text.encode()) <= MAX_README_BYTES
    first = _commands(README)[:3]
    assert [c[:2] for c in first] == [["bash", "setup.sh"], [".venv/bin/ecflow", "demo"], [".venv/bin/ruff", "check"]]
    assert (ROOT / "docs" / "figures" / "pipeline.png").is_file() and "docs/figures/pipeline.png" in text
    for link in re.findall(r"\]\(((?:docs|notebooks)/[^)#]+)\)", text):
        assert (ROOT / link).exists(), link


@pytest.mark.parametrize("inline", [False, True], ids=["blocks", "inline"])
@pytest.mark.parametrize("doc", DOCS, ids=lambda p: p.name)
def test_every_command_is_an_entry_point(doc, inline):
    for argv in _commands(doc, inline):
        what, args = _entry(argv)
        kind, _, name = what.partition(":")
        if kind == "file":
            assert (ROOT / name).is_file(), f"{doc.name}: {name} does not exist"
        elif kind == "module":
            assert importlib.util.find_spec(name) is not None, f"{doc.name}: no module {name}"
            if name == "ecflow_opt.eval.metaworld":
                _check_ecflow(["metaworld", *args], complete=not inline and "..." not in args)
        elif name == "ecflow":
            _check_ecflow(args, complete=not inline and "..." not in args)
        else:
            assert name in {"ruff", *TOOLS} or (ROOT / argv[0]).exists(), f"{doc.name}: unknown command {argv}"


def test_readme_python_example_runs():
    (example,) = [b for b in _blocks(README, "python") if "solve_horizon" in b]
    scope: dict = {}
    with contextlib.redirect_stdout(io.StringIO()) as out:
        exec(compile(example, "README.md", "exec"), scope)  # noqa: S102  (the README's own code)
    assert scope["sol"].ok and scope["q"].shape[1] == 7
    assert out.getvalue().startswith("True solved (8, 7)")
