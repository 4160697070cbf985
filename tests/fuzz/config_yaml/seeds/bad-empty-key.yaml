# expect: mapping key is empty; keys are names such as length_m ({file}:2)
"": 1
