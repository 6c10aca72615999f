"""The training program of a config: per-run hyperparameters (``hparams``), the run
axis (``experiment``), ``make_train`` (``train``), its spread over devices
(``parallel``) and the programs built once per process (``programs``). Pure and
jittable; the host loop that drives it is ``apfjax.host``."""
