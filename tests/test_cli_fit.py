"""`bayesval fit DATA.csv --column d`: the ranking table, the JSON rows, and clear input errors."""

from __future__ import annotations

import json

import numpy as np
import pytest
from scipy import stats
from typer.testing import CliRunner

from bayesval.cli import app
from bayesval.errors import ParameterError
from bayesval.likelihood.data import read_column

runner = CliRunner()


def write_csv(path, values, column="d"):
    lines = [f"case,{column}"] + [f"{i},{v}" for i, v in enumerate(values)]
    path.write_text("\n".join(lines) + "\n")
    return path


@pytest.fixture
def beta_csv(tmp_path):
    y = stats.beta(2.0, 8.0).rvs(size=1500, random_state=np.random.default_rng(1))
    return write_csv(tmp_path / "d.csv", y)


def test_fit_prints_the_table_and_writes_rows_in_rank_order(beta_csv, tmp_path):
    out = tmp_path / "rank.json"
    result = runner.invoke(app, ["fit", str(beta_csv), "--column", "d", "--families",
                                 "beta,norm,skewnorm,gamma", "--json", str(out)])
    assert result.exit_code == 0, result.output
    assert "beta" in result.output and "SSE" in result.output
    rows = json.loads(out.read_text())
    assert [set(r) for r in rows] == [{"family", "sse", "aic", "bic", "ks", "params", "fit_seconds",
                                       "skipped"}] * 4
    sse = [r["sse"] for r in rows]
    assert sse == sorted(sse)
    beta = next(r for r in rows if r["family"] == "beta")
    assert beta["params"]["loc"] == 0.0 and beta["params"]["scale"] == 1.0 and beta["skipped"] is None


def test_rank_option_orders_by_that_metric_and_skipped_rows_come_last(tmp_path):
    y = stats.norm(0.05, 0.05).rvs(size=800, random_state=np.random.default_rng(2))
    assert (y < 0).any()
    csv = write_csv(tmp_path / "n.csv", y)
    out = tmp_path / "rank.json"
    result = runner.invoke(app, ["fit", str(csv), "-c", "d", "--rank", "aic", "--families",
                                 "beta,norm,t,pareto,logistic", "--json", str(out)])
    assert result.exit_code == 0, result.output
    rows = json.loads(out.read_text())
    assert [r["family"] for r in rows[-2:]] == ["beta", "pareto"]
    assert all("support" in r["skipped"] and r["aic"] is None for r in rows[-2:])
    aic = [r["aic"] for r in rows[:3]]
    assert aic == sorted(aic) and rows[0]["family"] == "norm"
    assert "skipped" in result.output


def test_nan_in_the_csv_is_an_error_naming_the_file_column_and_row(tmp_path):
    csv = write_csv(tmp_path / "bad.csv", [0.1, 0.2, "nan", 0.3])
    result = runner.invoke(app, ["fit", str(csv), "--column", "d"])
    assert result.exit_code == 2
    assert "bad.csv" in result.output and "d (row 3" in result.output and "NaN" in result.output


def test_non_numeric_and_missing_values_are_errors_naming_the_row(tmp_path):
    csv = write_csv(tmp_path / "text.csv", [0.1, "abc", 0.3])
    with pytest.raises(ParameterError) as info:
        read_column(csv, "d")
    assert info.value.field == "d (row 2, line 3)" and info.value.value == "abc"
    assert info.value.source == str(csv)
    csv = write_csv(tmp_path / "empty.csv", [0.1, "", 0.3])
    with pytest.raises(ParameterError, match="empty cell"):
        read_column(csv, "d")


def test_missing_column_file_and_unknown_family_are_clear_errors(beta_csv, tmp_path):
    result = runner.invoke(app, ["fit", str(beta_csv), "--column", "dx"])
    assert result.exit_code == 2 and "dx" in result.output and "header" in result.output
    result = runner.invoke(app, ["fit", str(tmp_path / "none.csv"), "--column", "d"])
    assert result.exit_code == 2 and "not found" in result.output
    result = runner.invoke(app, ["fit", str(beta_csv), "--column", "d", "--families", "beta,gauss"])
    assert result.exit_code == 2 and "gauss" in result.output and "laplace_asymmetric" in result.output
    result = runner.invoke(app, ["fit", str(beta_csv), "--column", "d", "--rank", "r2"])
    assert result.exit_code == 2 and "--rank" in result.output


def test_read_column_reads_floats_and_skips_blank_lines(tmp_path):
    path = tmp_path / "d.csv"
    path.write_text("a,d\n1,0.5\n\n2,1e-3\n3, 0.25 \n")
    np.testing.assert_array_equal(read_column(path, "d"), [0.5, 1e-3, 0.25])
