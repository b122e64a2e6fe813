"""The documentation cannot drift: the configs reference is the schemas' own output, every key has a
meaning, every command the README and the docs name still runs, parses or validates, and the page of a
user's own problem runs as printed."""

import importlib
import itertools
import re
import shlex
from pathlib import Path

import jax.numpy as jnp
import pytest

from experiments import cli, config_reference
from experiments.config import apply_overrides, read

ROOT = Path(__file__).resolve().parent.parent
PAGES = [ROOT / "README.md", *sorted((ROOT / "docs").rglob("*.md")), ROOT / "benchmarks" / "README.md"]


def fenced(path: Path) -> list[str]:
    """The commands of a page's ```bash blocks, comments dropped."""
    out, inside = [], False
    for line in path.read_text().splitlines():
        if line.startswith("```"):
            inside = line.strip() == "```bash"
            continue
        if inside and line.split("#")[0].strip():
            out.append(line.split("  #")[0].strip())
    return out


def indented(path: Path) -> list[str]:
    """The commands of a page's indented code blocks (four spaces, outside fences)."""
    out, inside = [], False
    for line in path.read_text().splitlines():
        if line.startswith("```"):
            inside = not inside
        elif not inside and re.match(r"    (gtamp|python -m) ", line):
            out.append(line.strip())
    return out


def named(path: Path) -> list[str]:
    """The commands a page names in inline code, `{a,b}` alternatives expanded; those with placeholders
    (CONFIG, DIR, N, …) say how to call a command and are checked as its bare name."""
    out = []
    for cmd in re.findall(r"`((?:gtamp|python -m) [^`]+)`", path.read_text()):
        if re.search(r"\b[A-Z]+\b|…| \[", cmd):
            cmd = " ".join(cmd.split()[: 3 if cmd.startswith("python") else 2])
        parts = re.split(r"\{([^}]*)\}", cmd)
        for choice in itertools.product(*[p.split(",") for p in parts[1::2]]):
            out.append("".join(a + b for a, b in itertools.zip_longest(parts[::2], choice, fillvalue="")))
    return out


COMMANDS = sorted({c for page in PAGES for c in fenced(page) + named(page) + indented(page)})


def test_the_configs_reference_is_the_schemas_own_output():
    assert (ROOT / "docs" / "configs.md").read_text() == config_reference.reference(), (
        "docs/configs.md is stale: run python -m experiments.config_reference"
    )


def test_every_key_of_every_schema_has_a_meaning():
    empty = [line for line in config_reference.reference().splitlines() if line.endswith("|  |")]
    assert not empty, f"keys without a meaning (give the field a comment or name it in its docstring): {empty}"


def test_the_pages_name_commands():
    assert "gtamp run configs/blackbox/griewank10.toml" in COMMANDS and "python -m pytest -q" in COMMANDS
    readme = fenced(ROOT / "README.md")
    assert [c for c in readme if c.startswith("python -m pip install")] == [readme[0]], "one install, first"
    assert any(c.startswith("python -m experiments.bench_domains --stage eval") for c in COMMANDS)


def check_gtamp(argv: list[str], capsys) -> None:
    """A `gtamp` command parses; a config it names exists and validates with its overrides."""
    if len(argv) == 1:
        with pytest.raises(SystemExit) as stop:
            cli.main([argv[0], "--help"])
        assert stop.value.code == 0
        return
    if argv[0] in ("run", "train", "sweep"):
        if argv[0] == "sweep":
            from experiments import sweep

            assert sweep.jobs(apply_overrides(read(ROOT / argv[1]), [a for a in argv[2:] if "=" in a]))[0]
        else:
            cli.load(argv[0], str(ROOT / argv[1]), [a for a in argv[2:] if "=" in a])
        return
    with pytest.raises(SystemExit) as stop:
        cli.main([*argv, "--help"])
    assert stop.value.code == 0
    shown = capsys.readouterr().out
    assert all(a.split("=")[0] in shown for a in argv if a.startswith("--"))


def check_module(argv: list[str], capsys) -> None:
    """A `python -m X` command (ours or a tool's, such as cocopp): the module's parser knows every option
    the page gives it."""
    module = importlib.import_module(argv[0])
    with pytest.raises(SystemExit) as stop:
        module.main(["--help"])
    assert stop.value.code in (0, None)  # sys.exit() and sys.exit(0) both succeed
    text = capsys.readouterr().out
    missing = [a for a in argv[1:] if a.startswith("--") and a not in text]
    assert not missing, f"{argv[0]} has no options {missing}"


@pytest.mark.parametrize("command", COMMANDS)
def test_every_named_command_parses_and_its_config_validates(command, capsys, needs_extra):
    argv = shlex.split(command)
    if argv[:4] == ["python", "-m", "pip", "install"]:
        extras = re.search(r"\.\[([\w,]+)\]", command)
        declared = (ROOT / "pyproject.toml").read_text()
        assert extras and all(f"\n{e} = [" in declared for e in extras.group(1).split(","))
        assert "-c constraints.txt" in command and (ROOT / "constraints.txt").exists()
        if command in fenced(ROOT / "README.md"):
            assert command in (ROOT / ".ci" / "run").read_text().splitlines(), "the README's install command is CI's"
    elif argv[:3] == ["python", "-m", "pytest"]:
        if command in fenced(ROOT / "README.md"):
            assert command in (ROOT / ".ci" / "run").read_text().splitlines(), "the README's test command is CI's"
        marks = [w for a, b in itertools.pairwise(argv[3:]) if a == "-m" for w in re.findall(r"\w+", b) if w != "not"]
        assert all(f'"{m}:' in (ROOT / "pyproject.toml").read_text() for m in marks), marks
    elif argv[:2] == ["python", "-m"]:
        if argv[2] == "cocopp":
            needs_extra("bbob")
        check_module(argv[2:], capsys)
    else:
        assert argv[0] == "gtamp", command
        check_gtamp(argv[1:], capsys)


@pytest.mark.slow
def test_the_fenced_commands_run_in_a_fresh_folder(tmp_path, monkeypatch, capsys):
    """The README's main job and the sweep guide's two commands, run from an empty folder that sees only
    the configs, each with a smaller budget so the suite stays short."""
    (tmp_path / "configs").symlink_to(ROOT / "configs")
    monkeypatch.chdir(tmp_path)
    runs = [c for c in COMMANDS if c.startswith("gtamp ") and any(c in fenced(p) for p in PAGES)]
    assert runs == [
        "gtamp report results/voo_omega",
        "gtamp run configs/blackbox/griewank10.toml",
        "gtamp sweep configs/sweeps/voo_omega.toml",
    ]
    small = {"run": ["budget=40", "seeds=2", "--quiet"], "sweep": ["seeds=1", "sweep.workers=1", "--quiet"]}
    for command in (runs[1], runs[2], runs[0]):
        argv = shlex.split(command)[1:]
        assert cli.main(argv + small.get(argv[0], [])) == 0, command
    out = capsys.readouterr().out
    assert "| voo |" in out and (tmp_path / "results/griewank10/runs.jsonl").exists()
    assert (tmp_path / "results/voo_omega").is_dir()


def test_the_readme_pictures_and_the_api_pages_cover_what_they_name():
    readme = (ROOT / "README.md").read_text()
    pictures = re.findall(r"!\[[^\]]*\]\(([^)]+)\)", readme)
    assert len(pictures) == 2 and all((ROOT / p).is_file() for p in pictures)
    api = "".join(p.read_text() for p in (ROOT / "docs" / "api").glob("*.md"))
    modules = [
        ".".join(p.relative_to(ROOT).with_suffix("").parts)
        for package in ("gtamp_jax", "envs")
        for p in (ROOT / package).rglob("*.py")
        if p.name != "__init__.py"
    ]
    missing = [m for m in modules if f"::: {m}\n" not in api and not m.startswith("gtamp_jax.optimizers.")]
    assert not missing, f"public modules without an API page entry: {missing}"


def blocks(path: Path) -> list[tuple[str, str]]:
    """A page's fenced blocks as (language, text), "" for a block with none (printed output)."""
    return re.findall(r"^```(\w*)\n(.*?)^```$", path.read_text(), re.S | re.M)


@pytest.mark.slow
def test_the_own_problem_page_runs_and_both_planners_go_through_the_gate(capsys):
    page = ROOT / "docs" / "own-problem.md"
    ((_, code), (_, shown)) = [b for b in blocks(page) if b[0] in ("python", "")]
    assert len(code.splitlines()) < 40
    space: dict = {}
    exec(compile(code, str(page), "exec"), space)
    printed = capsys.readouterr().out.splitlines()
    assert printed == shown.splitlines()
    gate = space["Gate"]()
    assert space["tree"].num_infeasible > 0  # moves through the wall were tried and rejected
    for res in (space["tree"], space["queue"]):
        assert res.status == "goal" and res.best_return > 0.9
        state = gate.init_state()
        for depth, kappa in enumerate(res.best_plan):
            out = gate.step(state, jnp.int32(depth), jnp.asarray(kappa))
            assert bool(out.feasible)
            state = out.state
        assert bool(out.goal)


def test_the_code_and_the_pages_cite_what_a_reader_can_open():
    """No section marks of notes the repository does not hold: the papers and the pages are in
    docs/references.md."""
    files = [*PAGES, *ROOT.glob("configs/**/*.toml")]
    files += [p for d in ("gtamp_jax", "envs", "experiments", "tests") for p in (ROOT / d).rglob("*.py")]
    cited = [
        f"{p.relative_to(ROOT)}:{i}"
        for p in files
        for i, line in enumerate(p.read_text().splitlines(), 1)
        if "\u00a7" in line
    ]
    assert not cited, cited
