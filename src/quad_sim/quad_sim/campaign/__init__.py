"""Monte Carlo robustness campaigns: many sampled worlds, every controller set on each.

- :mod:`.spec`: the campaign file (``config/campaigns/``), validated;
- :mod:`.worlds`: world i's scenario and conditions from (seed, i) only;
- :mod:`.flights`: a chunk of worlds on the batch engine, each flight's figures;
- :mod:`.stats`: bootstrap and exact binomial intervals, paired differences;
- :mod:`.report`: the merged table, its summary and figures;
- :mod:`.cli`: ``run_campaign``, on a Dask cluster or a local one.

docs/campaigns.md describes what a campaign answers and how to read it.
"""
