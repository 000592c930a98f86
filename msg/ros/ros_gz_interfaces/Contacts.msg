std_msgs/Header header                      # Time stamp
ros_gz_interfaces/Contact[] contacts        # List of contacts
