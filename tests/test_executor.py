"""Where a study's tasks run (`mjhop.executor`)."""

from __future__ import annotations

import math
from functools import partial

import pytest

from mjhop.errors import UserInputError
from mjhop.executor import check_address, map_local


def test_local_processes_give_the_results_in_order_as_this_process_does():
    items = list(range(7))
    seen: list[tuple[int, int]] = []
    spread = map_local(partial(math.pow, 2.0), items, jobs=2, progress=lambda done, total: seen.append((done, total)))
    assert spread == [2.0**i for i in items] == map_local(partial(math.pow, 2.0), items, jobs=1)
    assert seen == [(i, 7) for i in range(1, 8)]


def test_a_scheduler_address_must_name_its_scheme_and_port():
    with pytest.raises(UserInputError, match="Dask scheduler address"):
        check_address("localhost:8786")
