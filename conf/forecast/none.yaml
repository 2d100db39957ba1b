# No forecast: the observation holds no look-ahead (Table 1's protocol).
name: none
horizon: 0
