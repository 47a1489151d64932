# Sample inventory: the seed's robot, and a fleet group of robots deployed together.
# Each robot names its spec in host_vars/<host>.yml (mapkeeper_spec).
all:
  children:
    fleet:
      hosts:
        rosorin:
          ansible_host: rosorin-wifi
          ansible_user: burgerbarn
