{loop: {period_ms: 5, cpu: 0}, motion: {setpoint_deg: -30}, rig_name: 'bob''s rig'}
