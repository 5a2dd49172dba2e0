# bag_recorder parameters: bag_recorder --ros-args --params-file config/bag_recorder.yaml
bag_recorder:
  ros__parameters:
    output: ""                 # bag directory to create; "" -> bag_<date>_<time>
    topics: [""]               # topics to record; [""] or unset: every topic discovered
    exclude: ["/rosout", "/parameter_events"]
    discovery_period: 1.0      # seconds between graph re-scans for new topics
    queue_depth: 1000          # subscription history depth
    max_bag_size: 0            # bytes per file before starting the next (0: no split)
    max_bag_duration: 0.0      # seconds per file before starting the next (0: no split)
    counts_file: ""            # JSON per-topic counts; "" -> <output>/counts.json
