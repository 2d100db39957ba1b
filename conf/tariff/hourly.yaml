# Hourly prices and carbon from a CSV: timestamp (ISO 8601 with offset, on the hour), price, carbon_intensity.
defaults:
  - flat
  - _self_
kind: hourly
carrier: electricity        # the carrier the file prices (the others stay flat)
path: ???
