"""Layout families: seeded draws, the held-out family and ``family:NAME:SEED`` names."""

from __future__ import annotations

import pytest

from agvsim.layout import FAMILIES, LayoutError, resolve_layout
from agvsim.layout.family import family


def test_a_draw_is_a_function_of_its_seed():
    train = family("train")
    assert train.sample(3) == train.sample(3)
    assert len({train.sample(s) for s in range(10)}) > 5
    assert resolve_layout("family:heldout:3") == family("heldout").layout(3)


def test_no_held_out_warehouse_is_a_training_one():
    train, held = FAMILIES["train"], FAMILIES["heldout"]
    assert train.group_width[1] < held.group_width[0]  # shelf rows of 2-4 against 5-6
    assert not set(train.io) & set(held.io)
    widths = {train.sample(s).group_width for s in range(50)}
    assert widths <= {2, 3, 4} and {held.sample(s).group_width for s in range(50)} <= {5, 6}


def test_a_draw_for_a_fleet_has_room_for_it():
    layout = family("train").layout([0, 1, 2], n_agvs=64, cells_per_agv=4)
    assert len(layout.start_cells) >= 256


@pytest.mark.parametrize("name", ["family:nope:1", "family:train", "family:train:x", "family:train:-1"])
def test_bad_family_names_are_one_line(name):
    with pytest.raises(LayoutError) as err:
        resolve_layout(name)
    assert "\n" not in str(err.value)
