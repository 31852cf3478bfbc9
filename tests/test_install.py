"""sphnb as a user installs it: a wheel, not the source tree. `sphnb validate` finds its cases
as package data, not through the source tree (which a wheel does not have)."""
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def installed(tmp_path_factory):
    """sphnb built as a wheel and installed (without dependencies) into a folder of its own."""
    tmp = tmp_path_factory.mktemp("install")
    pip = [sys.executable, "-m", "pip", "--disable-pip-version-check", "-q"]
    subprocess.run(pip + ["wheel", "--no-deps", "-w", str(tmp / "wheel"), str(ROOT)], check=True,
                   capture_output=True)
    wheel = next((tmp / "wheel").glob("sphnb-*.whl"))
    subprocess.run(pip + ["install", "--no-deps", "--target", str(tmp / "site"), str(wheel)], check=True,
                   capture_output=True)
    return tmp


def run_installed(installed, *args, code=None):
    """Run `python -m sphnb.cli ARGS` (or `python -c CODE`) from an empty directory, importing
    the installed copy only."""
    cwd = installed / "elsewhere"
    cwd.mkdir(exist_ok=True)
    command = [sys.executable, "-c", code] if code else [sys.executable, "-m", "sphnb.cli", *map(str, args)]
    return subprocess.run(command, cwd=cwd, env={"PYTHONPATH": str(installed / "site"), "PATH": "/usr/bin:/bin"},
                          capture_output=True, text=True, timeout=600)


def test_the_wheel_ships_the_cases_and_finds_them_from_anywhere(installed):
    r = run_installed(installed, code=(
        "import sphnb, sphnb.validation as v\n"
        "print(sphnb.__file__)\n"
        "for c in v.CASES.values(): print(v.shipped_case(c.config))\n"))
    assert r.returncode == 0, r.stderr
    lines = r.stdout.split()
    assert lines[0].startswith(str(installed / "site"))
    assert len(lines) > 5 and all(Path(p).is_file() and str(installed / "site") in p for p in lines[1:])
    splash = installed / "site" / "sphnb" / "configs" / "splash.toml"
    r = run_installed(installed, "check", splash)
    assert r.returncode == 0 and "10401 fluid" in r.stdout, r.stderr


def test_validate_errors_are_one_line(installed):
    r = run_installed(installed, "validate", "no_such_case")
    assert r.returncode == 2 and "Traceback" not in r.stderr
    assert r.stderr.strip().count("\n") == 0 and "unknown validation case" in r.stderr


@pytest.mark.slow
def test_validate_quick_runs_from_an_installed_copy(installed):
    out = installed / "elsewhere" / "v"
    r = run_installed(installed, "validate", "hydrostatic", "--quick", "--out", out)
    assert r.returncode == 0, r.stderr
    assert (out / "validation.md").is_file() and "hydrostatic" in (out / "validation.md").read_text()


def test_a_source_checkout_imported_without_installing_finds_its_cases(tmp_path):
    """CI installs the wheel and then runs pytest from the checkout, where `import sphnb` finds
    the source tree (which has no sphnb/configs package): the cases come from configs/."""
    r = subprocess.run([sys.executable, "-I", "-c",
                        "import sys; sys.path.insert(0, sys.argv[1])\n"
                        # an editable install of this checkout would map sphnb.configs: drop it
                        "sys.meta_path = [f for f in sys.meta_path if 'editable' not in repr(f).lower()]\n"
                        "import importlib.util, sphnb, sphnb.validation as v\n"
                        "assert importlib.util.find_spec('sphnb.configs') is None, 'mapped'\n"
                        "print(sphnb.__file__); print(v.shipped_case('validation/hydrostatic.toml'))",
                        str(ROOT)], cwd=tmp_path, capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stderr
    source, case = r.stdout.split()
    assert source == str(ROOT / "sphnb" / "__init__.py")
    assert case == str(ROOT / "configs" / "validation" / "hydrostatic.toml")
