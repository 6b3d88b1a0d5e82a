"""MAVLink link to PX4: URLs and transports, the offboard link, PX4 specifics,
and :mod:`onboard.link.frames`, the only onboard module that knows NED/FRD.

    from onboard.link.mavlink_link import LinkConfig, MavLink
    link = MavLink(LinkConfig(url="udp://:14540", sysid=1))
    state = link.poll(now)                     # every tick; z-up onboard.runtime.types.VehicleState
    link.send_attitude_target(now, q_enu_flu, thrust_0_1)
"""
