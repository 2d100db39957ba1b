# Manually balanced substations: each takes its design flow all season (common in Chinese secondary networks):
# the plant's supply temperature is the only lever, and the buildings with oversized emitters overheat.
mode: constant
