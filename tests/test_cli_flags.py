"""Command-line flags that could write hostile text where it does harm: refused in one line (exit 2)."""

from __future__ import annotations

import pytest

from uavcosim.errors import PlantSetupError
from uavcosim.plants.jsbsim import parse_flightgear


@pytest.mark.parametrize("spec", ['a"b:5550', "host/><output:5550", "a b:5550", "-lead:5550", "x" * 300 + ":5550",
                                  "a..b:5550", "::1:5550"])
def test_a_flightgear_host_must_be_a_host_name_or_an_address(spec):
    with pytest.raises(PlantSetupError, match="host name or an IP address"):
        parse_flightgear(spec)


@pytest.mark.parametrize(("spec", "want"), [("127.0.0.1:5501", ("127.0.0.1", 5501)), ("fg-box.local:5550",
                                           ("fg-box.local", 5550)), (":5600", ("127.0.0.1", 5600))])
def test_good_flightgear_addresses(spec, want):
    assert parse_flightgear(spec) == want


def test_a_quote_in_the_flightgear_host_is_one_line_exit_2(tmp_path, capsys):
    from uavcosim.cli import main

    code = main(["run", "case1_static", "--out", str(tmp_path / "x"), "--flightgear", 'evil"host:5550'])
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2 and len(err) == 1 and "host name or an IP address" in err[0], err
    assert not (tmp_path / "x").exists()


@pytest.mark.parametrize("flags", [["--flightgear", "127.0.0.1:5550"], ["--aircraft-dir", "."]])
def test_an_option_the_plant_does_not_take_is_a_usage_error_before_flying(tmp_path, capsys, flags):
    from uavcosim.cli import main

    code = main(["run", "case1_static", "--plant", "simplified", "--out", str(tmp_path / "x"), *flags])
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2 and len(err) == 1 and "simplified plant does not take" in err[0] and "jsbsim" in err[0], err
    assert not (tmp_path / "x").exists()
