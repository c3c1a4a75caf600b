"""docs/campaign.md documents what the code accepts: every field of every manoeuvre a study may name,
with its default, and the timeouts the campaign waits."""

from __future__ import annotations

import dataclasses
import re
from pathlib import Path

import pytest

from bayesval.campaign import execution
from bayesval.manoeuvres import MANOEUVRES

DOC = (Path(__file__).resolve().parents[1] / "docs" / "campaign.md").read_text(encoding="utf-8")


def manoeuvre_rows() -> dict[str, str]:
    """The rows of the Manoeuvres table, joined per manoeuvre name."""
    section = DOC.split("### Manoeuvres", 1)[1].split("\n## ", 1)[0]
    rows: dict[str, str] = {}
    name = None
    for line in section.splitlines():
        cells = [c.strip() for c in line.strip().strip("|").split("|")]
        if not line.startswith("|") or len(cells) < 4 or (cells[0] and set(cells[0]) <= set("-")):
            continue
        m = re.match(r"`([a-z\-]+)`", cells[0])
        if m:
            name = m.group(1)
        if name is not None:
            rows[name] = rows.get(name, "") + " ".join(cells[1:]) + "\n"
    return rows


@pytest.mark.parametrize("name", list(MANOEUVRES))
def test_every_manoeuvre_field_is_documented_with_its_default(name):
    text = manoeuvre_rows()[name]
    for field in dataclasses.fields(MANOEUVRES[name]):
        if field.name == "name":
            continue
        assert f"`{field.name}`" in text, (name, field.name)
        default = ("none" if field.default is None else f"{field.default:.3f}" if field.name == "speed"
                   else f"{field.default:g}")
        assert re.search(rf"`{re.escape(default)}(\.0)?[`…]", text), (name, field.name, default)


def test_the_documented_timeouts_are_the_code_s():
    assert f"within **{execution.CONNECT_TIMEOUT:g} s**" in DOC
    assert f"no worker at all for {execution.WORKER_TIMEOUT:g} s" in DOC
