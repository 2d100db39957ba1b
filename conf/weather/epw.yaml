# Real weather from EnergyPlus EPW files (torchdh.weather.read_epw_season).
# One season per file: seeds are ignored, a city repeated in a batch gets the same season.
kind: epw
start: "02-01"          # MM-DD, 00:00 local standard time; may wrap the year end for typical-year files
n_hours: 2002
year: null              # null: the year on the file's start row (solar geometry only)
albedo: 0.2
files:                  # city -> path of its .epw file (only the cities you use need one)
  Beijing: ${oc.env:TORCHDH_EPW_DIR,data/epw}/CHN_Beijing.epw
