"""Scale-out on a Dask cluster (``pip install 'dcoc[cluster]'``), through the seams the algorithms already use:

- :func:`use_cluster` / :func:`current_executor` (:mod:`.executor`): independent work -- a study's gain sweep, the
  batches of a Monte Carlo -- mapped over the workers;
- :class:`DaskBackend` (:mod:`.backend`): the kernel backend ``"dask"``, the base-trajectory level pass with its
  start states sharded over the workers;
- :class:`ShardedOperator` (:mod:`.sharded`): a successor operator held by the workers in slabs of the slowest
  axis, swept by Jacobi with a halo exchange, for grids too large for one machine.

Every result is the local one, bit for bit (the tests compare them on a two-worker ``LocalCluster``).
"""

from .backend import DaskBackend
from .executor import DaskExecutor, LocalExecutor, current_executor, use_cluster
from .sharded import ShardedOperator

__all__ = ["use_cluster", "current_executor", "LocalExecutor", "DaskExecutor", "DaskBackend", "ShardedOperator"]
