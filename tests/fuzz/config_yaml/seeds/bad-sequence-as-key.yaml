# expect: mapping key is a sequence; keys are names such as length_m ({file}:2)
[plant, modes]: 4
