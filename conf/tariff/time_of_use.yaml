# Electricity by clock hour: the valley 20:00-08:00 of northern China's electric heating (Shandong's heating-season
# TOU hours, confirmed; the 0.30 valley price of Beijing's coal-to-electricity scheme is UNVERIFIED); peak 0.49, the
# flat price (0.4883) rounded, set here on its own (overriding tariff.price.electricity leaves it). Heat and gas stay flat.
defaults:
  - flat
  - _self_
kind: time_of_use
periods:
  - {start: 20, end: 8, price: 0.30}
  - {start: 8, end: 20, price: 0.49}
