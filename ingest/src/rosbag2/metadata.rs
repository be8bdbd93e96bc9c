//! `metadata.yaml`, the index of a rosbag2 directory: written as version 9
//! (Jazzy), read leniently from version 4 on (fields added later default).

use std::collections::BTreeMap;

use serde::{Deserialize, Serialize};

/// The version meshwatch writes.
pub(crate) const WRITE_VERSION: u32 = 9;

/// What `ros_distro` says in the bags meshwatch writes.
pub(crate) const DISTRO: &str = "meshwatch";

#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub(crate) struct Nanoseconds {
    pub nanoseconds: u64,
}

#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub(crate) struct SinceEpoch {
    pub nanoseconds_since_epoch: u64,
}

#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub(crate) struct TopicMetadata {
    pub name: String,
    #[serde(rename = "type")]
    pub type_name: String,
    pub serialization_format: String,
    /// A YAML string up to version 8, a list from version 9.
    #[serde(default)]
    pub offered_qos_profiles: serde_yaml::Value,
    #[serde(default)]
    pub type_description_hash: String,
}

#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub(crate) struct TopicWithCount {
    pub topic_metadata: TopicMetadata,
    pub message_count: u64,
}

#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub(crate) struct FileInfo {
    pub path: String,
    pub starting_time: SinceEpoch,
    pub duration: Nanoseconds,
    pub message_count: u64,
}

/// `rosbag2_bagfile_information`.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub(crate) struct BagInfo {
    pub version: u32,
    pub storage_identifier: String,
    pub duration: Nanoseconds,
    pub starting_time: SinceEpoch,
    pub message_count: u64,
    pub topics_with_message_count: Vec<TopicWithCount>,
    #[serde(default)]
    pub compression_format: String,
    #[serde(default)]
    pub compression_mode: String,
    pub relative_file_paths: Vec<String>,
    #[serde(default)]
    pub files: Vec<FileInfo>,
    #[serde(default)]
    pub custom_data: Option<BTreeMap<String, String>>,
    #[serde(default)]
    pub ros_distro: Option<String>,
}

#[derive(Serialize, Deserialize)]
struct MetadataFile {
    rosbag2_bagfile_information: BagInfo,
}

impl BagInfo {
    /// The whole `metadata.yaml` text.
    pub(crate) fn to_yaml_file(&self) -> Result<String, serde_yaml::Error> {
        serde_yaml::to_string(&MetadataFile {
            rosbag2_bagfile_information: self.clone(),
        })
    }

    /// The inner map alone, as rosbag2 stores it in its sqlite `metadata`
    /// table and its MCAP `rosbag2` metadata record.
    pub(crate) fn to_yaml_inner(&self) -> Result<String, serde_yaml::Error> {
        serde_yaml::to_string(self)
    }

    pub(crate) fn from_yaml_file(text: &str) -> Result<Self, serde_yaml::Error> {
        Ok(serde_yaml::from_str::<MetadataFile>(text)?.rosbag2_bagfile_information)
    }

    pub(crate) fn from_yaml_inner(text: &str) -> Result<Self, serde_yaml::Error> {
        serde_yaml::from_str(text)
    }
}

/// Metadata maps as `custom_data`, one entry `name/key` per value.
pub(crate) fn flatten_custom_data(
    maps: &BTreeMap<String, BTreeMap<String, String>>,
) -> BTreeMap<String, String> {
    maps.iter()
        .flat_map(|(name, map)| {
            map.iter()
                .map(move |(k, v)| (format!("{name}/{k}"), v.clone()))
        })
        .collect()
}

/// The inverse of [`flatten_custom_data`]; a key with no `/` (custom data
/// another tool wrote) goes to the map named `custom_data`.
pub(crate) fn unflatten_custom_data(
    custom: &BTreeMap<String, String>,
) -> BTreeMap<String, BTreeMap<String, String>> {
    let mut maps: BTreeMap<String, BTreeMap<String, String>> = BTreeMap::new();
    for (key, value) in custom {
        let (name, key) = key.split_once('/').unwrap_or(("custom_data", key));
        maps.entry(name.to_owned())
            .or_default()
            .insert(key.to_owned(), value.clone());
    }
    maps
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn custom_data_flattens_and_back() {
        let maps = BTreeMap::from([(
            "mission".to_owned(),
            BTreeMap::from([("mission.toml".to_owned(), "[model]\ndt = 0.1\n".to_owned())]),
        )]);
        let flat = flatten_custom_data(&maps);
        assert_eq!(flat["mission/mission.toml"], "[model]\ndt = 0.1\n");
        assert_eq!(unflatten_custom_data(&flat), maps);
    }

    #[test]
    fn version_5_metadata_without_later_fields_parses() {
        let text = "\
rosbag2_bagfile_information:
  version: 5
  storage_identifier: sqlite3
  duration:
    nanoseconds: 10
  starting_time:
    nanoseconds_since_epoch: 1
  message_count: 2
  topics_with_message_count:
    - topic_metadata:
        name: /robot1/odom
        type: nav_msgs/msg/Odometry
        serialization_format: cdr
        offered_qos_profiles: \"- history: 3\\n  depth: 0\"
      message_count: 2
  compression_format: \"\"
  compression_mode: \"\"
  relative_file_paths:
    - bag_0.db3
  files:
    - path: bag_0.db3
      starting_time:
        nanoseconds_since_epoch: 1
      duration:
        nanoseconds: 10
      message_count: 2
";
        let info = BagInfo::from_yaml_file(text).unwrap();
        assert_eq!(info.version, 5);
        assert_eq!(
            info.topics_with_message_count[0].topic_metadata.type_name,
            "nav_msgs/msg/Odometry"
        );
        assert_eq!(info.custom_data, None);
        assert_eq!(info.relative_file_paths, ["bag_0.db3"]);
    }
}
