# expect: preset: unknown preset lab, did you mean lab-rig? (built-in presets: lab-rig, paper-simulation) ({file}:2)
preset: lab
