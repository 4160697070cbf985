end: true
