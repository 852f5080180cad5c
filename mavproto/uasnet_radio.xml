<?xml version="1.0"?>
<!--
  uasnet sensor-radio dialect (thesis ch. 3 "communication protocol").

  Standalone on purpose: no <include>common.xml</include>. The radio is its own
  MAVLink component (system id 1+k, component id 158 = MAV_COMP_ID_PERIPHERAL);
  its HEARTBEAT is encoded with the common dialect on the same socket, and every
  radio message below lives in the free id range 42000-42019, which neither
  common.xml nor the dialects that ship with pymavlink (ardupilotmega, all,
  development, ...) use, so a common-dialect client (MAVSDK, QGC, MAVProxy)
  simply drops them as unknown ids and this dialect never shadows a standard one.

  Units are in the field names. Sensor id 65535 means "no sensor". Every message
  fits a MAVLink 2 payload (< 255 bytes); per-sensor arrays are chunked. See
  docs/radio.md for the exchange, its timing and what is simulated.
-->
<mavlink>
  <version>1</version>
  <dialect>0</dialect>
  <enums>
    <enum name="UASNET_TX_OUTCOME">
      <description>What happened to one UAV's transmission in a frame (the simulation's bookkeeping; a real radio sees only data or a timeout / CRC failure).</description>
      <entry value="0" name="UASNET_TX_IDLE"><description>The UAV scheduled nobody (or did not beacon before the window closed).</description></entry>
      <entry value="1" name="UASNET_TX_SUCCESS"><description>The data packets got through.</description></entry>
      <entry value="2" name="UASNET_TX_FADED"><description>The sensor transmitted but the aged channel did not clear the SNR threshold.</description></entry>
      <entry value="3" name="UASNET_TX_NO_ENERGY"><description>The sensor heard the beacon but had too little battery to transmit.</description></entry>
      <entry value="4" name="UASNET_TX_COLLIDED"><description>A lower-index UAV beaconed the same sensor this frame; this UAV was not answered.</description></entry>
      <entry value="5" name="UASNET_TX_OUT_OF_RANGE"><description>The beaconed sensor is outside the radio's coverage and did not hear the beacon.</description></entry>
    </enum>
    <enum name="UASNET_PROBLEM">
      <description>The decision problem of the scenario.</description>
      <entry value="0" name="UASNET_PROBLEM_PACKET_LOSS"><description>Thesis ch. 3 (MADRL-SA).</description></entry>
      <entry value="1" name="UASNET_PROBLEM_AOI"><description>Thesis ch. 4 (MF-HPPO).</description></entry>
    </enum>
  </enums>
  <messages>
    <message id="42000" name="UASNET_RADIO_SCAN">
      <description>UAV to radio, once per frame: scan the field (the sensors' replies to the UAV's probe give the channel). Answered with CHANNEL_REPORT, PATH_GAIN and SWARM_STATE chunks of the current frame once the current frame is at least frame_index.</description>
      <field type="uint32_t" name="frame_index">Earliest frame the UAV wants a report of (the radio stays silent while its current frame is older).</field>
    </message>
    <message id="42001" name="UASNET_CHANNEL_REPORT">
      <description>Radio to UAV: the sensors that answered this frame's scan (those within coverage) and the channel gain |h_est|^2 measured from their replies.</description>
      <field type="uint32_t" name="frame_index">Frame this report belongs to.</field>
      <field type="double" name="frame_time_s" units="s">Mission time at the start of the frame.</field>
      <field type="uint16_t" name="sensor_count">Sensors in the field (J).</field>
      <field type="uint16_t" name="answered_count">Sensors that answered in total (over all chunks).</field>
      <field type="uint8_t" name="chunk_index">This chunk (0-based).</field>
      <field type="uint8_t" name="chunk_count">Chunks of this report (at least 1, also when nobody answered).</field>
      <field type="uint8_t" name="entry_count">Valid entries in this chunk.</field>
      <field type="uint16_t[20]" name="sensor_id">Sensors that answered.</field>
      <field type="double[20]" name="gain_db" units="dB">Measured channel power gain of each (small-scale fading included).</field>
    </message>
    <message id="42002" name="UASNET_PATH_GAIN">
      <description>Radio to UAV: the large-scale (path-loss only) gain to every sensor at the UAV's position this frame, a contiguous block of sensors per chunk.</description>
      <field type="uint32_t" name="frame_index">Frame.</field>
      <field type="uint16_t" name="first_sensor">Sensor id of entry 0.</field>
      <field type="uint8_t" name="entry_count">Valid entries.</field>
      <field type="uint8_t" name="chunk_index">This chunk.</field>
      <field type="uint8_t" name="chunk_count">Chunks per frame.</field>
      <field type="double[28]" name="mean_gain_db" units="dB">Mean gain of sensors first_sensor .. first_sensor + entry_count - 1.</field>
    </message>
    <message id="42003" name="UASNET_SWARM_STATE">
      <description>Radio to UAV: what the swarm shares at the start of the frame: the pooled age of information of every sensor and the mean-field inputs (the other UAVs' last velocity commands and sensor picks; zero in the packet-loss problem). Contiguous block of sensors per chunk.</description>
      <field type="uint32_t" name="frame_index">Frame.</field>
      <field type="uint16_t" name="first_sensor">Sensor id of entry 0.</field>
      <field type="uint8_t" name="entry_count">Valid entries.</field>
      <field type="uint8_t" name="chunk_index">This chunk.</field>
      <field type="uint8_t" name="chunk_count">Chunks per frame.</field>
      <field type="double" name="mean_field_velocity_n_m_s" units="m/s">Mean of the other UAVs' last north velocity commands.</field>
      <field type="double" name="mean_field_velocity_e_m_s" units="m/s">Mean of the other UAVs' last east velocity commands.</field>
      <field type="double[13]" name="aoi_s" units="s">Pooled age of information of each sensor.</field>
      <field type="double[13]" name="sensor_share">Share of the other UAVs that scheduled each sensor last frame.</field>
    </message>
    <message id="42004" name="UASNET_BEACON">
      <description>UAV to radio: the scheduling beacon of the frame, naming the sensor (65535: nobody) and the modulation. The velocity command rides along for the swarm's mean field. Duplicates are idempotent (the first beacon of a frame counts); a duplicate after the frame was resolved makes the radio resend its result.</description>
      <field type="uint32_t" name="frame_index">Frame.</field>
      <field type="uint16_t" name="sensor_id">Scheduled sensor, 65535 for none.</field>
      <field type="uint8_t" name="modulation">phi in 1..max_modulation (1 BPSK, 2 QPSK, 3 8PSK, 4+ 2^phi-QAM); ignored in the AoI problem (fixed modulation).</field>
      <field type="float" name="speed_m_s" units="m/s">Cruise speed decided for the frame (logged).</field>
      <field type="double" name="velocity_n_m_s" units="m/s">Horizontal velocity command, north (AoI problem).</field>
      <field type="double" name="velocity_e_m_s" units="m/s">Horizontal velocity command, east (AoI problem).</field>
    </message>
    <message id="42005" name="UASNET_SENSOR_DATA">
      <description>Radio to UAV: the scheduled sensor's data packets as received, with the control segment: battery and queue as they were before this transmission, and the sensor's visit records (the frame in which each UAV's beacon last reached it).</description>
      <field type="uint32_t" name="frame_index">Frame.</field>
      <field type="uint16_t" name="sensor_id">Sensor.</field>
      <field type="uint8_t" name="packets">Data packets delivered.</field>
      <field type="uint16_t" name="battery_units">Battery level reported (units).</field>
      <field type="uint16_t" name="queue_packets">Queue length reported (packets).</field>
      <field type="double" name="sample_time_s" units="s">Generation time of the sample carried (for the age of information).</field>
      <field type="uint8_t" name="uav_count">Valid entries of visit_frame.</field>
      <field type="int32_t[32]" name="visit_frame">TVR: frame index of each UAV's last beacon to this sensor (time = frame x dt_frame_s); -1 never.</field>
    </message>
    <message id="42006" name="UASNET_TX_STATUS">
      <description>Radio to UAV, once per frame after the beacons were resolved: the outcome of the UAV's transmission. Simulation bookkeeping: a real radio could only tell a timeout (no answer) from a CRC failure (an answer that did not decode).</description>
      <field type="uint32_t" name="frame_index">Frame.</field>
      <field type="uint16_t" name="sensor_id">Sensor scheduled (65535: none).</field>
      <field type="uint8_t" name="outcome" enum="UASNET_TX_OUTCOME">Outcome.</field>
      <field type="uint8_t" name="packets">Packets delivered (0 unless SUCCESS).</field>
      <field type="uint8_t" name="beacon_received">1 if the radio got this UAV's beacon for the frame, 0 if the window closed without it.</field>
    </message>
    <message id="42007" name="UASNET_DATA_ACK">
      <description>UAV to radio (to the sensor): acknowledges the data packets of a frame.</description>
      <field type="uint32_t" name="frame_index">Frame of the data acknowledged.</field>
      <field type="uint16_t" name="sensor_id">Sensor.</field>
      <field type="uint8_t" name="packets">Packets received.</field>
    </message>
    <message id="42008" name="UASNET_SURVEY_REQUEST">
      <description>UAV to radio: send the survey (sensor positions and the field's constants). Answered with SENSOR_SURVEY chunks.</description>
      <field type="uint16_t" name="first_sensor">First sensor wanted (0: all).</field>
    </message>
    <message id="42009" name="UASNET_SENSOR_SURVEY">
      <description>Radio to UAV: the surveyed sensor positions (area NED frame), a contiguous block per chunk, and the constants a UAV needs to read the other messages.</description>
      <field type="uint16_t" name="sensor_count">Sensors in the field (J).</field>
      <field type="uint8_t" name="uav_count">UAVs in the fleet (I).</field>
      <field type="uint8_t" name="uav_index">Which UAV this radio serves (0-based; system id - 1).</field>
      <field type="uint8_t" name="problem" enum="UASNET_PROBLEM">Decision problem.</field>
      <field type="double" name="dt_frame_s" units="s">Decision frame.</field>
      <field type="uint16_t" name="first_sensor">Sensor id of entry 0.</field>
      <field type="uint8_t" name="entry_count">Valid entries.</field>
      <field type="uint8_t" name="chunk_index">This chunk.</field>
      <field type="uint8_t" name="chunk_count">Chunks.</field>
      <field type="double[13]" name="north_m" units="m">Sensor north positions.</field>
      <field type="double[13]" name="east_m" units="m">Sensor east positions.</field>
    </message>
  </messages>
</mavlink>
