//! QoS profiles as rosbag2 records them (`offered_qos_profiles`: a YAML
//! sequence of profiles, policy names as strings, metadata version 9 and
//! later, as in Jazzy and Kilted).

/// Reliability policy.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Reliability {
    /// Retransmit until acknowledged.
    Reliable,
    /// Send once.
    BestEffort,
}

/// Durability policy.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Durability {
    /// Late subscribers get nothing old.
    Volatile,
    /// Late subscribers get the last `depth` samples (latched).
    TransientLocal,
}

/// A publisher's QoS profile (history keep-last; deadline, lifespan and
/// liveliness lease are written as infinite, liveliness automatic).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Qos {
    /// Keep-last depth (samples).
    pub depth: u32,
    /// Reliability.
    pub reliability: Reliability,
    /// Durability.
    pub durability: Durability,
}

impl Default for Qos {
    /// Reliable, volatile, keep-last 10 (rclcpp's default).
    fn default() -> Self {
        Qos { depth: 10, reliability: Reliability::Reliable, durability: Durability::Volatile }
    }
}

impl Qos {
    /// Reliable, transient local, keep-last 1 (latched topics: markers, /tf_static, /robot_description).
    pub fn latched() -> Qos {
        Qos { depth: 1, reliability: Reliability::Reliable, durability: Durability::TransientLocal }
    }

    /// The QoS shatter's node uses on `topic` (issue 7): latched for
    /// `/tf_static`, `/robot_description` and `markers`, the default otherwise.
    pub fn for_topic(topic: &str) -> Qos {
        let last = topic.rsplit('/').next().unwrap_or(topic);
        if matches!(last, "tf_static" | "robot_description" | "markers") {
            Qos::latched()
        } else {
            Qos::default()
        }
    }

    /// The `offered_qos_profiles` YAML of a topic offered with this one profile,
    /// exactly as rosbag2's yaml-cpp writes it.
    pub fn offered_profiles_yaml(&self) -> String {
        // RMW_DURATION_INFINITE as rosbag2 records it.
        const INF: &str = "\n    sec: 9223372036\n    nsec: 854775807";
        let reliability = match self.reliability {
            Reliability::Reliable => "reliable",
            Reliability::BestEffort => "best_effort",
        };
        let durability = match self.durability {
            Durability::Volatile => "volatile",
            Durability::TransientLocal => "transient_local",
        };
        format!(
            "- history: keep_last\n  depth: {}\n  reliability: {reliability}\n  durability: {durability}\n  deadline:{INF}\n  lifespan:{INF}\n  liveliness: automatic\n  liveliness_lease_duration:{INF}\n  avoid_ros_namespace_conventions: false",
            self.depth
        )
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn yaml_parses_as_rosbag2s_layout() {
        let y = Qos::latched().offered_profiles_yaml();
        let v: serde_yaml_ng::Value = serde_yaml_ng::from_str(&y).unwrap();
        let p = &v[0];
        assert_eq!(p["history"].as_str(), Some("keep_last"));
        assert_eq!(p["depth"].as_u64(), Some(1));
        assert_eq!(p["durability"].as_str(), Some("transient_local"));
        assert_eq!(p["deadline"]["sec"].as_u64(), Some(9223372036));
        assert_eq!(p["liveliness_lease_duration"]["nsec"].as_u64(), Some(854775807));
        assert_eq!(p["avoid_ros_namespace_conventions"].as_bool(), Some(false));
        assert_eq!(Qos::for_topic("/shatter/markers"), Qos::latched());
        assert_eq!(Qos::for_topic("/impacts"), Qos::default());
    }
}
