"""Parameter-uncertainty sweeps and sensitivities of any scenario.

    from rom import sweep
    dists = {"mass": sweep.Normal(std=5.0), "height": sweep.LogNormal(cv=0.1)}
    res = sweep.run_sweep(sweep.sdof_drop_outputs, sweep.sdof_drop_base(), dists, n=10**5,
                          chunk_size=8192, out_dir="runs/drop")
    res.statistics("peak_load_n", threshold=4500.0)

* distributions and samplers: :mod:`rom.sweep._distributions`
* the chunked, sharded, resumable runner: :mod:`rom.sweep._runner`
* statistics with confidence intervals: :mod:`rom.sweep._statistics`
* reparameterisation gradients, local sensitivities, Sobol indices, tornado: :mod:`rom.sweep._sensitivity`
* plots: :mod:`rom.sweep._plots`
* across the processes of a ``jax.distributed`` job: :mod:`rom.sweep._distributed`
* scenarios owned here (free ROM simulation, analytic SDOF drop stand-in): :mod:`rom.sweep._scenarios`
"""

from ._distributed import distributed_statistic_gradient, distributed_sweep
from ._distributions import (
    SAMPLERS,
    AbstractDistribution,
    LogNormal,
    MultivariateNormal,
    Normal,
    ParameterSpace,
    Uniform,
    UnitSampler,
)
from ._failures import percentile_bounds, rerun_failed
from ._plots import histogram_plot, percentile_band_plot, percentile_bands, tornado_plot
from ._runner import CaseEvaluator, SweepResult, load_sweep, peak_memory_mb, run_sweep
from ._scenarios import (
    DROP_SWEEP_SETTINGS,
    FreeScenario,
    default_free_model,
    drop_scenario,
    gust_scenario,
    sdof_drop_base,
    sdof_drop_outputs,
)
from ._sensitivity import (
    GradientSums,
    gradient_chunk_sums,
    gradient_statistics,
    local_sensitivities,
    regression_sensitivities,
    sobol_from_rows,
    sobol_indices,
    statistic_gradient,
    tornado,
)
from ._statistics import exceedance, mean_ci, percentile_ci, percentiles_ci, summarize

__all__ = [
    "SAMPLERS",
    "AbstractDistribution",
    "CaseEvaluator",
    "FreeScenario",
    "GradientSums",
    "LogNormal",
    "MultivariateNormal",
    "Normal",
    "ParameterSpace",
    "SweepResult",
    "Uniform",
    "UnitSampler",
    "default_free_model",
    "distributed_statistic_gradient",
    "distributed_sweep",
    "exceedance",
    "gradient_chunk_sums",
    "gradient_statistics",
    "histogram_plot",
    "load_sweep",
    "local_sensitivities",
    "regression_sensitivities",
    "drop_scenario",
    "gust_scenario",
    "DROP_SWEEP_SETTINGS",
    "mean_ci",
    "peak_memory_mb",
    "percentile_band_plot",
    "percentile_bands",
    "percentile_ci",
    "percentiles_ci",
    "percentile_bounds",
    "rerun_failed",
    "run_sweep",
    "sdof_drop_base",
    "sdof_drop_outputs",
    "sobol_from_rows",
    "sobol_indices",
    "statistic_gradient",
    "summarize",
    "tornado",
    "tornado_plot",
]
