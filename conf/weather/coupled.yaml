# Synthetic seasons whose cold spells come with clear skies (torchdh.weather.synthetic):
# in northern China's winter, outbreaks of the Siberian high bring cold, dry, clear air for several
# days, and mild spells come with cloud. The coupling is the correlation of the two latent daily
# processes (the anomaly and the clearness copula), each keeping its own persistence. -0.5 is a
# reasoned choice, NOT a fitted value: no station record was available to fit it here; fit it from
# a site's EPW file (daily mean-temperature anomaly vs daily clear-sky index) before relying on it.
# Table 2's per-city statistics hold with it (tests/test_weather.py calibrates both).
defaults:
  - synthetic
  - _self_
anomaly_clearness_corr: -0.5
