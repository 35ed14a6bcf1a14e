"""Monte-Carlo design sweeps of the two-link arm: ``flexwarp sweep CONFIG.toml --out DIR``.

A sweep draws N samples of two-link fields (flexwarp.scenes.TwoLinkSpec), cuts them into chunks, runs each chunk
as one heterogeneous batch to t_end and writes one row per sample with its parameters, metrics (with units) and
final solver status. The config's keys, the output files and the metrics are described in docs/sweep_format.md,
generated from the declarations in fields.py, distributions.py, metrics.py and files.py.

Modules: fields (the config's declared keys), distributions, config (reading), sampling, specs (sample -> arm,
validity, derived columns), metrics, chunk (one heterogeneous batch), files (output folder, resume), backends
(local threads, Ray), report (influence, plots), run (run_sweep), docs (the reference's generator).
"""
from flexwarp.studies.sweep.chunk import Job, simulate_chunk
from flexwarp.studies.sweep.config import SweepConfig
from flexwarp.studies.sweep.distributions import DISTRIBUTIONS, Distribution
from flexwarp.studies.sweep.fields import SAMPLERS
from flexwarp.studies.sweep.files import STATUS_CHUNK_FAILED, load_results, read_columns, read_rows
from flexwarp.studies.sweep.metrics import METRIC_NAMES, METRICS, settling_time
from flexwarp.studies.sweep.report import influence, report_from_folder, write_report
from flexwarp.studies.sweep.run import SweepResult, run_sweep
from flexwarp.studies.sweep.sampling import sample_values, unit_samples

__all__ = [
    "DISTRIBUTIONS", "METRICS", "METRIC_NAMES", "SAMPLERS", "STATUS_CHUNK_FAILED", "Distribution", "Job",
    "SweepConfig", "SweepResult", "influence", "load_results", "read_columns", "read_rows", "report_from_folder",
    "run_sweep", "sample_values", "settling_time", "simulate_chunk", "unit_samples", "write_report",
]
