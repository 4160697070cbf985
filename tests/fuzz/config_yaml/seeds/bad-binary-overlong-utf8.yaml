# expect: binary data: invalid UTF-8 byte sequence (expected UTF-8 text) ({file}:2)
rig_name: "À¯"
