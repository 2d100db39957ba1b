# @package env.seasons.randomize
# Domain randomisation of the training pool (env.seasons): every training season draws these synthetic-weather
# parameters uniformly in [low, high] from its own random stream (torchdh.weather.synthetic.season_parameters).
# The dataset, the baseline fits and the test seasons keep the calibrated generator. Ranges are reasoned, not
# fitted: they span what Table 2's cities differ by and what one city sees across winters.
temp_shift: [-2.0, 2.0]         # K on the city's season-mean temperature (Table 2's cities span -3.4 .. 6.9 C;
                                # one city's winters differ by about 1-2 K year to year)
temp_scale: [0.85, 1.15]        # factor on the spread about the season mean (std To 5.8-10.0 K across cities)
clearness_scale: [0.9, 1.1]     # factor on the daily clear-sky index (capped at weather.clearness_max)
anomaly_ar: [0.4, 0.8]          # day-to-day persistence of the temperature anomaly (default 0.6)
clearness_ar: [0.2, 0.6]        # persistence of the clearness (default 0.4)
anomaly_clearness_corr: [-0.6, 0.0]   # cold-clear coupling (weather=coupled uses -0.5)
