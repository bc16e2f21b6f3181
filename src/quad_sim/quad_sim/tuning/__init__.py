"""Gain tuning of the attitude cascades by metaheuristics (paper section 3.1, Fig. 4).

* :mod:`.optimizers`: ABC, GWO, Cuckoo Search, Moth Swarm, a modified Flower
  Pollination Algorithm and scipy's differential evolution behind one
  interface (pure);
* :mod:`.compiled`: the experiments of a whole population in the attitude
  stage's and the plant's numba kernels (pure);
* :mod:`.objective`: the ITAE experiments and penalties, batched and as the
  scalar reference on the full plant (pure);
* :mod:`.config`: ``config/tuning.yaml`` (bounds, experiment, penalties);
* :mod:`.output`, :mod:`.cli`: the ``tune_gains`` command.

See ``README.md`` beside this file.
"""
