"""Campaigns: many stops over scenarios x strategies x seeds on a Dask cluster, as a Parquet
dataset with its manifest, summary table and plots.

:mod:`.cluster` gives the Dask client (a LocalCluster or an existing scheduler), :mod:`.runs` the
pure task a worker runs (one vectorised chunk of seeds), :mod:`.dataset` the files on disk,
:mod:`.summary` the figures per strategy and scenario, :mod:`.paired` the statistics of the
paired comparisons, :mod:`.command` ``antislip campaign``.
Dask, pyarrow and pandas are imported only by the modules that need them.
"""
