"""Backend adapters, one module per upstream package, named so none shadows it (``osqp_``)."""
