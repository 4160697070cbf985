# expect: identification.travel_limit_deg (150) must be <= supervisor.theta_limit_deg (120) ({file}:3)
identification:
  travel_limit_deg: 150
