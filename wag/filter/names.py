"""Names of the filter's registered schemes, without importing them (configuration checks)."""

#: The resampling schemes of :data:`wag.filter.resampling.RESAMPLERS` (a test keeps them equal).
RESAMPLER_NAMES = ("multinomial", "residual", "stratified", "systematic")
