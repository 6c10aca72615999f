"""The training program of a config: per-run hyperparameters (``hparams``), the run
axis (``experiment``), ``make_train`` (``train``) and its spread over devices
(``parallel``). Pure and jittable; the host loop that drives it is ``apfjax.host``."""
