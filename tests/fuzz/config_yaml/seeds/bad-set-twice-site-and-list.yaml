# expect: plant.pzt.sites is set twice (as part of plant.pzt.sites.0.start_m and plant.pzt.sites); first at line 2 ({file}:5)
plant.pzt.sites.0.start_m: 0.1
plant:
  pzt:
    sites: []
