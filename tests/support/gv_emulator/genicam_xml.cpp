// The node kinds and their elements follow GenApi schema 1.1 as Aravis 0.8.26 parses them
// (arvgc.c's node table; Aravis' own src/arv-fake-camera.xml for the layout of each kind).

#include "gv_emulator/genicam_xml.h"

#include <utility>
#include <vector>

#include <fmt/format.h>

namespace omnicap::test::gv {
namespace {

/// A register node on the device's port.
std::string reg(const char* kind, const std::string& name, std::uint32_t address, int length,
                const char* access, const std::string& extra = "", bool is_signed = false) {
  const bool is_float = std::string(kind) == "FloatReg";
  return fmt::format(
      "<{0} Name=\"{1}\"><Address>0x{2:x}</Address>{5}<Length>{3}</Length>"
      "<AccessMode>{4}</AccessMode><pPort>Device</pPort><Cachable>NoCache</Cachable>{6}"
      "<Endianess>BigEndian</Endianess></{0}>\n",
      kind, name, address, length, access, extra,
      is_float ? "" : (is_signed ? "<Sign>Signed</Sign>" : "<Sign>Unsigned</Sign>"));
}

std::string int_reg(const std::string& name, std::uint32_t address, const char* access = "RW",
                    int length = 4, const std::string& index = "") {
  return reg("IntReg", name, address, length, access, index);
}

/// An Integer feature over its own register.
std::string integer(const std::string& name, std::uint32_t address, const std::string& limits,
                    const char* access = "RW", int length = 4, const std::string& index = "") {
  return fmt::format(
             "<Integer Name=\"{0}\" NameSpace=\"Standard\"><pValue>{0}Reg</pValue>{1}"
             "</Integer>\n",
             name, limits) +
         int_reg(name + "Reg", address, access, length, index);
}

std::string command(const std::string& name, std::uint32_t address, int value = 1) {
  return fmt::format(
             "<Command Name=\"{0}\" NameSpace=\"Standard\"><pValue>{0}Reg</pValue>"
             "<CommandValue>{1}</CommandValue></Command>\n",
             name, value) +
         int_reg(name + "Reg", address, "WO");
}

std::string boolean(const std::string& name, std::uint32_t address, const std::string& index = "") {
  return fmt::format(
             "<Boolean Name=\"{0}\" NameSpace=\"Standard\"><pValue>{0}Reg</pValue>"
             "<OnValue>1</OnValue><OffValue>0</OffValue></Boolean>\n",
             name) +
         int_reg(name + "Reg", address, "RW", 4, index);
}

std::string enumeration(const std::string& name, std::uint32_t address,
                        const std::vector<std::pair<std::string, std::uint32_t>>& entries,
                        const char* access = "RW") {
  std::string s = fmt::format("<Enumeration Name=\"{}\" NameSpace=\"Standard\">", name);
  for (const auto& [entry, value] : entries) {
    s += fmt::format("<EnumEntry Name=\"{}\" NameSpace=\"Standard\"><Value>{}</Value></EnumEntry>",
                     entry, value);
  }
  s += fmt::format("<pValue>{}Reg</pValue></Enumeration>\n", name);
  return s + int_reg(name + "Reg", address, access);
}

std::string float_feature(const std::string& name, std::uint32_t address, double min, double max) {
  return fmt::format(
             "<Float Name=\"{0}\" NameSpace=\"Standard\"><pValue>{0}Reg</pValue>"
             "<Min>{1}</Min><Max>{2}</Max></Float>\n",
             name, min, max) +
         reg("FloatReg", name + "Reg", address, 8, "RW");
}

std::string string_reg(const std::string& name, std::uint32_t address, int length) {
  return fmt::format(
      "<StringReg Name=\"{}\" NameSpace=\"Standard\"><Address>0x{:x}</Address>"
      "<Length>{}</Length><AccessMode>RO</AccessMode><pPort>Device</pPort>"
      "</StringReg>\n",
      name, address, length);
}

/// A chunk: an 8-byte value at offset 0 of the chunk's data, reached through a port of its own.
std::string chunk(const std::string& name, std::uint32_t id, bool is_float) {
  const std::string port = "ChunkPort" + name;
  std::string s;
  if (is_float) {
    s = fmt::format(
        "<FloatReg Name=\"Chunk{0}\" NameSpace=\"Standard\"><Address>0</Address>"
        "<Length>8</Length><AccessMode>RO</AccessMode><pPort>{1}</pPort>"
        "<Cachable>NoCache</Cachable><Endianess>BigEndian</Endianess></FloatReg>\n",
        name, port);
  } else {
    s = fmt::format(
        "<IntReg Name=\"Chunk{0}\" NameSpace=\"Standard\"><Address>0</Address>"
        "<Length>8</Length><AccessMode>RO</AccessMode><pPort>{1}</pPort>"
        "<Cachable>NoCache</Cachable><Sign>Unsigned</Sign>"
        "<Endianess>BigEndian</Endianess></IntReg>\n",
        name, port);
  }
  return s + fmt::format("<Port Name=\"{}\"><ChunkID>{:08X}</ChunkID></Port>\n", port, id);
}

}  // namespace

std::string genicam_xml(const std::string& model, int sensor_width, int sensor_height) {
  using namespace feature;
  std::string x = fmt::format(
      "<?xml version=\"1.0\" encoding=\"utf-8\"?>\n"
      "<RegisterDescription ModelName=\"{}\" VendorName=\"omnicap\" StandardNameSpace=\"None\" "
      "SchemaMajorVersion=\"1\" SchemaMinorVersion=\"1\" SchemaSubMinorVersion=\"0\" "
      "MajorVersion=\"1\" MinorVersion=\"0\" SubMinorVersion=\"0\" "
      "ToolTip=\"omnicap's GigE Vision emulator (tests only)\" ProductGuid=\"0\" VersionGuid=\"0\" "
      "xmlns=\"http://www.genicam.org/GenApi/Version_1_1\" "
      "xmlns:xsi=\"http://www.w3.org/2001/XMLSchema-instance\" "
      "xsi:schemaLocation=\"http://www.genicam.org/GenApi/Version_1_1 "
      "GenApiSchema_Version_1_1.xsd\">\n",
      model);
  x += "<Category Name=\"Root\" NameSpace=\"Standard\">";
  for (const char* f : {"DeviceVendorName",
                        "DeviceModelName",
                        "DeviceSerialNumber",
                        "SensorWidth",
                        "SensorHeight",
                        "Width",
                        "Height",
                        "OffsetX",
                        "OffsetY",
                        "PixelFormat",
                        "PayloadSize",
                        "AcquisitionMode",
                        "AcquisitionStart",
                        "AcquisitionStop",
                        "AcquisitionFrameRate",
                        "TriggerSelector",
                        "TriggerMode",
                        "TriggerSource",
                        "TriggerSoftware",
                        "ExposureTime",
                        "Gain",
                        "ChunkModeActive",
                        "ChunkSelector",
                        "ChunkEnable",
                        "PtpEnable",
                        "PtpStatus",
                        "PtpDataSetLatch",
                        "PtpOffsetFromMaster",
                        "GevTimestampTickFrequency",
                        "TimestampLatch",
                        "TimestampLatchValue",
                        "ActionDeviceKey",
                        "ActionSelector",
                        "ActionGroupKey",
                        "ActionGroupMask",
                        "TLParamsLocked"}) {
    x += fmt::format("<pFeature>{}</pFeature>", f);
  }
  x += "</Category>\n";
  x += string_reg("DeviceVendorName", 0x48, 32);
  x += string_reg("DeviceModelName", 0x68, 32);
  x += string_reg("DeviceSerialNumber", 0xD8, 16);
  x += integer("SensorWidth", kSensorWidth, "", "RO");
  x += integer("SensorHeight", kSensorHeight, "", "RO");
  x += integer("Width", kWidth, fmt::format("<Min>8</Min><Max>{}</Max><Inc>4</Inc>", sensor_width));
  x += integer("Height", kHeight,
               fmt::format("<Min>8</Min><Max>{}</Max><Inc>1</Inc>", sensor_height));
  x += integer("OffsetX", kOffsetX, fmt::format("<Min>0</Min><Max>{}</Max>", sensor_width - 8));
  x += integer("OffsetY", kOffsetY, fmt::format("<Min>0</Min><Max>{}</Max>", sensor_height - 8));
  x += enumeration("PixelFormat", kPixelFormat, {{"Mono8", kMono8}});
  x += integer("PayloadSize", kPayloadSize, "", "RO");
  x += enumeration("AcquisitionMode", kAcquisitionMode, {{"Continuous", 0}});
  x += command("AcquisitionStart", kAcquisitionStart);
  x += command("AcquisitionStop", kAcquisitionStop);
  x += float_feature("AcquisitionFrameRate", kAcquisitionFrameRate, 0.1, 200);
  x += enumeration("TriggerSelector", kTriggerSelector, {{"FrameStart", 0}});
  x += enumeration("TriggerMode", kTriggerMode, {{"Off", 0}, {"On", 1}});
  x += enumeration("TriggerSource", kTriggerSource,
                   {{"Software", 0}, {"Action1", 1}, {"Action0", 2}});
  x += command("TriggerSoftware", kTriggerSoftware);
  x += float_feature("ExposureTime", kExposureTime, 10, 1'000'000);
  x += float_feature("Gain", kGain, 0, 24);
  x += integer("TLParamsLocked", kTlParamsLocked, "<Min>0</Min><Max>1</Max>");
  // Chunks: the selector picks which chunk ChunkEnable is about (one register each).
  x += boolean("ChunkModeActive", kChunkModeActive);
  x += enumeration("ChunkSelector", kChunkSelector,
                   {{"Timestamp", 0}, {"FrameID", 1}, {"ExposureTime", 2}});
  x += boolean("ChunkEnable", kChunkEnable, "<pIndex Offset=\"4\">ChunkSelectorReg</pIndex>");
  x += chunk("Timestamp", kChunkIdTimestamp, false);
  x += chunk("FrameID", kChunkIdFrameId, false);
  x += chunk("ExposureTime", kChunkIdExposureTime, true);
  // PTP (SFNC 2.x, "Precision Time Protocol"): status and offset as the last latch saw them.
  x += boolean("PtpEnable", kPtpEnable);
  x += command("PtpDataSetLatch", kPtpDataSetLatch);
  x += enumeration("PtpStatus", kPtpStatus,
                   {{"Initializing", 1},
                    {"Faulty", 2},
                    {"Disabled", kPortDisabled},
                    {"Listening", kPortListening},
                    {"PreMaster", 5},
                    {"Master", 6},
                    {"Passive", 7},
                    {"Uncalibrated", kPortUncalibrated},
                    {"Slave", kPortSlave}},
                   "RO");
  x += "<Integer Name=\"PtpOffsetFromMaster\" NameSpace=\"Standard\">"
       "<pValue>PtpOffsetFromMasterReg</pValue></Integer>\n" +
       reg("IntReg", "PtpOffsetFromMasterReg", kPtpOffsetFromMaster, 8, "RO", "", true);
  // The timestamp (bootstrap 0x093C..0x094C).
  x += integer("GevTimestampTickFrequency", 0x093C, "", "RO", 8);
  x += command("TimestampLatch", 0x0944, 2);
  x += "<Integer Name=\"TimestampLatchValue\" NameSpace=\"Standard\">"
       "<pValue>TimestampLatchValueReg</pValue></Integer>\n" +
       int_reg("TimestampLatchValueReg", 0x0948, "RO", 8);
  // Actions: two action signals, ActionSelector 0 and 1 (TriggerSource Action0 and Action1),
  // each with its group key and mask.
  x += "<Integer Name=\"ActionSelector\" NameSpace=\"Standard\"><pValue>ActionSelectorValue"
       "</pValue><Min>0</Min><Max>1</Max></Integer>\n"
       "<Integer Name=\"ActionSelectorValue\"><Value>0</Value></Integer>\n";
  x += integer("ActionDeviceKey", kActionDeviceKey, "");
  x += integer("ActionGroupKey", kActionGroupKey, "", "RW", 4,
               "<pIndex Offset=\"16\">ActionSelectorValue</pIndex>");
  x += integer("ActionGroupMask", kActionGroupMask, "", "RW", 4,
               "<pIndex Offset=\"16\">ActionSelectorValue</pIndex>");
  x += "<Port Name=\"Device\" NameSpace=\"Standard\"/>\n</RegisterDescription>\n";
  return x;
}

}  // namespace omnicap::test::gv
