# Synthetic hourly heating seasons calibrated to the paper's Table 2 (torchdh.weather.synthetic).
# The one place for the generator's defaults: SyntheticWeatherConfig.default() reads this file, and a
# weather node must hold every field below (SyntheticWeatherConfig has no defaults of its own).
kind: synthetic
start: "02-01"          # MM-DD, 00:00 local (UTC+8). Feb 1: the table's solar statistics need a
                        # late-winter/spring sun (see docs/results.md, "Weather"); "12-15" is the paper's text.
n_hours: 2002           # paper: 83 days + 10 h
year: 2019              # calendar year for solar geometry (non-leap)
anomaly_std: 3.0        # K, daily temperature anomaly (before the per-city fitted scale)
anomaly_ar: 0.6         # day-to-day autocorrelation of the anomaly
diurnal_base: 1.5       # K, diurnal half-range on an overcast day (before scale)
diurnal_clear: 4.5      # K per unit clear-sky index added to the diurnal half-range
coldest_day: 20.0       # day of year of the annual temperature minimum
clearness_ar: 0.4       # day-to-day autocorrelation of the clearness copula
anomaly_clearness_corr: 0.0   # correlation of the daily anomaly and clearness processes; 0 = independent (Table 1's
                        # weather). weather=coupled: -0.5, cold spells under clear skies (conf/weather/coupled.yaml)
clearness_max: 1.15     # upper bound of the daily clear-sky index (GHI / Ineichen clear sky)
albedo: 0.2             # ground reflectance seen by the vertical facades
calibration_seeds: 256  # Monte Carlo seasons per city for the (cached) calibration
