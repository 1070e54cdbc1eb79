"""Backends for the tests: a compiled backend with one optional method taken away."""


class WithoutCellMaxima:
    """A backend as ``inner`` but without ``cell_maxima``: the per-level passes evaluate every successor."""

    def __init__(self, inner):
        self._inner = inner

    def __getattr__(self, name):
        if name == "cell_maxima":
            raise AttributeError(name)
        return getattr(self._inner, name)
