"""Which engine simulates the swarm: numpy everywhere, compiled where numba is."""

import numpy as np
import pytest

from crawler_sm_adrc.core import compiled, simulate
from crawler_sm_adrc.core.params import ParameterError
from crawler_sm_adrc.tools import tune
from crawler_sm_adrc.tuning.problem import make_problem
from crawler_sm_adrc.tuning import fitness


def test_auto_is_compiled_exactly_where_numba_is_installed(monkeypatch):
    assert fitness.resolve_engine("auto") == ("compiled" if compiled.AVAILABLE else "numpy")
    monkeypatch.setattr(compiled, "AVAILABLE", False)
    assert fitness.resolve_engine("auto") == "numpy"
    assert fitness.resolve_engine("numpy") == "numpy"


def test_compiled_without_numba_is_refused_with_the_way_out(monkeypatch):
    monkeypatch.setattr(compiled, "AVAILABLE", False)
    with pytest.raises(ParameterError, match=r"numba.*\[fast\].*--engine numpy"):
        fitness.resolve_engine("compiled")
    with pytest.raises(RuntimeError, match="numba"):
        compiled._require()


def test_an_unknown_engine_is_refused():
    with pytest.raises(ParameterError, match="engine must be one of"):
        fitness.resolve_engine("gpu")


def test_the_engine_chosen_on_the_command_line_reaches_the_simulation(monkeypatch):
    args = tune.build_parser().parse_args(["u", "--engine", "numpy"])
    assert args.engine == "numpy"
    problem = make_problem("u", engine=args.engine, horizon=1.0)
    assert problem.fitness.engine == "numpy"
    seen, real = [], simulate.run_batch
    monkeypatch.setattr(simulate, "run_batch", lambda *a, **k: seen.append(k["engine"]) or real(*a, **k))
    problem.fitness(np.tile(problem.init, (2, 1)))
    assert seen == ["numpy"]
