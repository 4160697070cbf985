# /etc/flexctl/flexctl.yaml: the lab PC's rig file, read by flexctl.service. Only what differs
# from the lab-rig preset is here; `flexctl config show --config /etc/flexctl/flexctl.yaml`
# prints the effective configuration with every key and unit.
preset: lab-rig
rig_name: lab-pc
daq:
  backend: comedi          # the real card; a missing device is an error, never a fallback
  device: /dev/comedi0
  calibration_file: ""     # empty: comedi's default softcal path for the board
loop:
  realtime: enforce        # refuse to start without SCHED_FIFO, mlockall and the DMA latency hold
  priority: 80
  cpu: 1                   # isolate it: isolcpus=1 nohz_full=1 rcu_nocbs=1 on the kernel line
