# bag_player parameters: bag_player --ros-args --params-file config/bag_player.yaml -p bag:=<dir>
bag_player:
  ros__parameters:
    bag: ""                    # rosbag2 directory (or .mcap file) to play
    rate: 1.0                  # playback speed factor
    loop: false                # restart at the end instead of exiting 0
    start_offset: 0.0          # seconds skipped from the bag's start (latched topics still restored)
    topics: [""]               # topics to play; [""] or unset: all
    exclude: [""]              # topics never played
    remap: [""]                # "from:=to" entries
    publish_clock: false       # publish /clock (bag time) for nodes run with use_sim_time
    wait_for_subscribers: 1    # matched subscriptions each non-latched topic waits for
    wait_timeout: 10.0         # seconds to wait for them before playing anyway
