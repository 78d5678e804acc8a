"""Every shell block of README.md and docs/*.md runs as written.

Each ```` ```bash ````, ```` ```sh ```` or ```` ```shell ```` block is run command by command
(one command per line; ``#`` lines skipped, ``\\`` continuations and ``<<EOF`` here-documents
kept with their command), each command by ``bash`` with ``-e -o pipefail``, from a fresh
temporary folder, with this environment's ``drake-manifold`` first on ``PATH``. A block stops
at its first failing command, and the failure names the document, the line and the command.
A block that needs a file creates it itself (``cat > plan.csv <<EOF``), and no block may
change the work tree: ``git status --porcelain`` is the same before and after.

The lines right before a block may hold one marker, an HTML comment that the rendered page
does not show, with directives separated by ``;``:

* ``<!-- test: skip (REASON) -->``: the block is not run; the reason is the skip message
  (the install line ``pip install -e ...`` is skipped so: CI runs it itself).
* ``<!-- test: slow (REASON) -->``: the block takes more than about 20 s and runs only with
  ``pytest -m slow``; without it a block runs in the default suite.
* ``<!-- test: --trials 1 -->``: a smaller setting: in every command of the block that has
  the option ``--trials``, its value becomes ``1``. A setting no command uses is an error.
* ``<!-- test: save NAME -->`` before a ```` ```python ```` block: that block is written to
  ``NAME`` in the temporary folder before each shell block of the same document runs (the
  README's "save this as myskills.py").

``pytest -rs tests/test_doc_shell_blocks.py`` lists the skipped blocks with their reasons.
"""

from __future__ import annotations

import dataclasses
import os
import re
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
DOCS = [ROOT / "README.md", *sorted((ROOT / "docs").glob("*.md"))]
_FENCE = re.compile(r"^```(\w*)[ \t]*\n(.*?)^```[ \t]*$", flags=re.S | re.M)
_MARKER = re.compile(r"<!--\s*test:((?:(?!-->).)*)-->\s*\Z", flags=re.S)
_HEREDOC = re.compile(r"<<-?\s*(['\"]?)(\w+)\1")
SHELLS = {"bash", "sh", "shell"}
#: Seconds a single command may take, in the default suite and under -m slow.
QUICK_TIMEOUT_S = 180
SLOW_TIMEOUT_S = 1800


@dataclasses.dataclass(frozen=True)
class Block:
    """One fenced block: where it is (``line``: its opening fence, from 1), its language and
    text, and its marker's directives."""

    doc: str
    line: int
    language: str
    text: str
    skip: str | None = None
    slow: str | None = None
    save: str | None = None
    settings: tuple[tuple[str, str], ...] = ()

    @property
    def where(self) -> str:
        return f"{self.doc}:{self.line}"


def parse_marker(text: str, where: str) -> dict:
    """The directives of a marker's text (what follows ``test:``), as ``Block`` fields.
    Raises ``ValueError`` naming ``where`` for a directive it does not know."""
    fields: dict = {"settings": []}
    for part in (p.strip() for p in text.split(";")):
        if not part:
            continue
        word, _, rest = part.partition(" ")
        reason = rest.strip()
        if word in ("skip", "slow"):
            if not (reason.startswith("(") and reason.endswith(")") and len(reason) > 2):
                raise ValueError(f"{where}: '{word}' needs a reason in parentheses: {part!r}")
            fields[word] = reason[1:-1]
        elif word == "save" and re.fullmatch(r"[\w.-]+", reason):
            fields["save"] = reason
        elif word.startswith("--") and reason and " " not in reason:
            fields["settings"].append((word, reason))
        else:
            raise ValueError(f"{where}: unknown test directive {part!r}")
    fields["settings"] = tuple(fields["settings"])
    return fields


def blocks(text: str, doc: str = "doc") -> list[Block]:
    """Every fenced block of a Markdown text, with the marker on the lines right before it."""
    out = []
    for match in _FENCE.finditer(text):
        before = text[: match.start()]
        line = before.count("\n") + 1  # the opening fence's line
        marker = _MARKER.search(before)
        fields = parse_marker(marker.group(1), f"{doc}:{line}") if marker else {}
        out.append(Block(doc, line, match.group(1), match.group(2), **fields))
    return out


def commands(text: str) -> list[tuple[int, str]]:
    """The commands of a shell block with their line numbers in it (from 0): ``#`` and blank
    lines left out, a ``\\`` continuation or a here-document kept with its command."""
    lines = text.splitlines()
    out, k = [], 0
    while k < len(lines):
        start, command = k, lines[k]
        k += 1
        if not command.strip() or command.lstrip().startswith("#"):
            continue
        while command.endswith("\\") and k < len(lines):
            command += "\n" + lines[k]
            k += 1
        heredoc = _HEREDOC.search(command)
        if heredoc:
            end = heredoc.group(2)
            while k < len(lines):
                command += "\n" + lines[k]
                k += 1
                if lines[k - 1].strip() == end:
                    break
            else:
                raise ValueError(f"line {start}: here-document without its {end} line")
        out.append((start, command))
    return out


def apply_settings(command: str, settings: tuple[tuple[str, str], ...]) -> tuple[str, set[str]]:
    """``command`` with each ``(option, value)`` of ``settings`` replacing that option's value
    where the command has it; also the options it replaced."""
    used = set()
    for option, value in settings:
        pattern = re.compile(rf"(?<!\S){re.escape(option)}(=|\s+)(?!-)\S+")
        command, n = pattern.subn(lambda m, o=option, v=value: f"{o}{m.group(1)}{v}", command)
        if n:
            used.add(option)
    return command, used


def _all_blocks() -> list[Block]:
    return [
        b
        for doc in DOCS
        for b in blocks(
            doc.read_text("utf-8"), doc.name if doc.parent == ROOT else f"docs/{doc.name}"
        )
    ]


ALL = _all_blocks()
SHELL = [b for b in ALL if b.language in SHELLS]


def _param(block: Block):
    marks = []
    if block.skip:
        marks.append(pytest.mark.skip(reason=f"{block.where}: {block.skip}"))
    elif block.slow:
        marks.append(pytest.mark.slow)
    return pytest.param(block, marks=marks, id=block.where)


def _saved_files(doc: str) -> dict[str, str]:
    return {b.save: b.text for b in ALL if b.doc == doc and b.save}


def run_block(block: Block, folder: Path, timeout_s: float) -> None:
    """Run ``block``'s commands in ``folder``; fail naming the first command that fails."""
    for name, text in _saved_files(block.doc).items():
        (folder / name).write_text(text, encoding="utf-8")
    env = dict(os.environ, MPLBACKEND="Agg", DRAKE_MANIFOLD_NO_PROGRESS="1")
    env["PATH"] = os.pathsep.join([str(Path(sys.executable).parent), env.get("PATH", "")])
    used: set[str] = set()
    for offset, command in commands(block.text):
        command, replaced = apply_settings(command, block.settings)
        used |= replaced
        result = subprocess.run(
            ["bash", "-e", "-o", "pipefail", "-c", command],
            cwd=folder,
            env=env,
            capture_output=True,
            text=True,
            timeout=timeout_s,
        )
        assert result.returncode == 0, (
            f"{block.doc}:{block.line + 1 + offset}: exit {result.returncode}: {command}\n"
            f"{result.stderr[-3000:]}"
        )
    unused = sorted({o for o, _ in block.settings} - used)
    assert not unused, f"{block.where}: no command has the marker's setting(s) {unused}"


# --- the parser --------------------------------------------------------------------------
SAMPLE = """Intro.

<!-- test: slow (a long one); --trials 1; --steps 2 -->
```bash
drake-manifold evaluate --trials 10 --json out/r.json   # a comment
# a comment line
drake-manifold walks --seeds 0-9 --steps=6 \\
    --out out/c
cat > plan.csv <<'EOF'
x,y
0.02,-0.04
EOF
```

<!-- test: skip (installs) -->
```sh
pip install -e .
```

<!-- test: save mine.py -->
```python
x = 1
```

```shell
ls
```
"""


def test_blocks_and_markers_are_parsed():
    found = blocks(SAMPLE)
    assert [b.language for b in found] == ["bash", "sh", "python", "shell"]
    slow, skip, saved, plain = found
    assert slow.slow == "a long one" and slow.settings == (("--trials", "1"), ("--steps", "2"))
    assert skip.skip == "installs" and saved.save == "mine.py" and saved.text == "x = 1\n"
    assert plain.skip is plain.slow is None and plain.line == 25
    assert [line for line, _ in commands(slow.text)] == [0, 2, 4]
    evaluate, walks, heredoc = (c for _, c in commands(slow.text))
    assert walks.endswith("--out out/c") and heredoc.endswith("0.02,-0.04\nEOF")
    assert apply_settings(evaluate, slow.settings) == (
        "drake-manifold evaluate --trials 1 --json out/r.json   # a comment",
        {"--trials"},
    )
    assert apply_settings(walks, slow.settings)[0].startswith(
        "drake-manifold walks --seeds 0-9 --steps=2"
    )


@pytest.mark.parametrize(
    "marker",
    ["slow", "skip ()", "skip because", "--trials", "fast (x)", "save a/b.py", "--x 1 2"],
)
def test_a_bad_marker_is_refused(marker):
    with pytest.raises(ValueError, match="doc:"):
        blocks(f"<!-- test: {marker} -->\n```bash\nls\n```\n")


def test_a_heredoc_without_its_end_is_refused():
    with pytest.raises(ValueError, match="EOF"):
        commands("cat > a <<EOF\nx\n")


def test_a_failing_command_names_its_line(tmp_path):
    block = blocks("<!-- test: --n 1 -->\n```bash\ntrue --n 5\nfalse\n```\n", "x.md")[0]
    with pytest.raises(AssertionError, match=r"x\.md:4: exit 1: false"):
        run_block(block, tmp_path, 30)


def test_an_unused_setting_is_refused(tmp_path):
    block = blocks("<!-- test: --trials 1 -->\n```bash\ntrue\n```\n", "x.md")[0]
    with pytest.raises(AssertionError, match="--trials"):
        run_block(block, tmp_path, 30)


# --- the documents -----------------------------------------------------------------------
def test_the_documents_have_shell_blocks_and_the_install_line_is_skipped():
    readme = [b for b in SHELL if b.doc == "README.md"]
    assert len(readme) >= 4
    installs = [b for b in SHELL if re.search(r"^\s*pip install", b.text, re.M)]
    assert installs and all(b.skip for b in installs)
    assert all(b.save for b in ALL if b.save) and all(b.language == "python" for b in ALL if b.save)


@pytest.mark.parametrize("block", [_param(b) for b in SHELL])
def test_shell_block_runs(block, tmp_path, unchanged_work_tree):
    run_block(block, tmp_path, SLOW_TIMEOUT_S if block.slow else QUICK_TIMEOUT_S)
