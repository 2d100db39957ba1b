# Electricity by clock hour: the valley 20:00-08:00 of northern China's electric heating (Shandong's heating-season
# TOU hours, confirmed; the 0.30 valley price of Beijing's coal-to-electricity scheme is UNVERIFIED); peak at the
# flat price. Heat and gas stay flat.
defaults:
  - flat
  - _self_
kind: time_of_use
periods:
  - {start: 20, end: 8, price: 0.30}
  - {start: 8, end: 20, price: 0.49}
