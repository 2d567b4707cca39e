-- MRÓWA position-packet protocol (docs/protocol.md) for Wireshark and tshark: the
-- records of `mrowa run --pcap` (link-layer type USER0, P9.4), one per chip-select
-- period: a 12-byte header, MOSI as the leg clocked it, MISO as the master clocked it.
-- Installed by `mrowa trace install`; or `tshark -X lua_script:bus/wireshark/mrowa.lua`.
-- Its tables repeat the spec's (as bus/sigrok/mrowa/frames.py does, for sigrok);
-- tests/test_bus_decoders.py checks both against the package's codec.

local mrowa = Proto("mrowa", "MRÓWA position-packet protocol")

-- Lua 5.2's bit32 where Wireshark has it, else Wireshark's own BitOp `bit` (Lua 5.4
-- builds have no bit32); BitOp's results are signed 32-bit, so every byte taken out is
-- masked to 0..255 and only equality against zero is asked of the rest
local bitops = bit32 or bit

local COMMANDS = {
  [0x00] = "NOP", [0x01] = "FOOT_TARGET", [0x02] = "JOINT_TARGETS", [0x03] = "TORQUE_ENABLE",
  [0x04] = "TORQUE_DISABLE", [0x05] = "SET_GAINS", [0x06] = "HOLD", [0x07] = "RESET",
  [0x08] = "EMERGENCY_STOP", [0x09] = "CLEAR_FAULTS", [0x0A] = "SET_WATCHDOG",
}
local RESULTS = {
  [0x00] = "OK", [0x01] = "OK_SOME_LOST", [0x02] = "NO_PREVIOUS", [0x10] = "CRC_ERROR",
  [0x11] = "LENGTH_ERROR", [0x12] = "VERSION_ERROR", [0x13] = "REPEATED_SEQ",
  [0x14] = "WRONG_SEQ", [0x15] = "UNKNOWN_COMMAND", [0x16] = "OUT_OF_RANGE",
  [0x17] = "UNREACHABLE", [0x20] = "ESTOP_LATCHED",
}
-- P5.1 payloads: field, bytes, signed, scale
local PAYLOADS = {
  [0x01] = {{"x_mm", 2, true, 10}, {"y_mm", 2, true, 10}, {"z_mm", 2, true, 10}, {"move_ms", 2, false, 1}},
  [0x02] = {{"q1_deg", 2, true, 100}, {"q2_deg", 2, true, 100}, {"q3_deg", 2, true, 100}, {"move_ms", 2, false, 1}},
  [0x05] = {{"kp", 2, false, 256}, {"kd", 2, false, 256}, {"joints", 1, false, 1}},
  [0x0A] = {{"timeout_ms", 2, false, 1}},
}
-- P3.1 in `mrowa crc list` order (the record's crc id): width, poly, init, refin, xorout
local CRCS = {
  [0] = {"none", 0, 0, 0, false, 0},
  {"CRC-8/SMBUS", 8, 0x07, 0x00, false, 0x00},
  {"CRC-8/AUTOSAR", 8, 0x2F, 0xFF, false, 0xFF},
  {"CRC-8/SAE-J1850", 8, 0x1D, 0xFF, false, 0xFF},
  {"CRC-16/IBM-3740", 16, 0x1021, 0xFFFF, false, 0x0000},
  {"CRC-16/XMODEM", 16, 0x1021, 0x0000, false, 0x0000},
  {"CRC-16/KERMIT", 16, 0x1021, 0x0000, true, 0x0000},
  {"CRC-16/ARC", 16, 0x8005, 0x0000, true, 0x0000},
  {"CRC-16/MODBUS", 16, 0x8005, 0xFFFF, true, 0x0000},
  {"CRC-16/DNP", 16, 0x3D65, 0x0000, true, 0xFFFF},
  {"CRC-16/EN-13757", 16, 0x3D65, 0x0000, false, 0xFFFF},
  {"CRC-16/OPENSAFETY-B", 16, 0x755B, 0x0000, false, 0x0000},
  {"CRC-32/ISO-HDLC", 32, 0x04C11DB7, 0xFFFFFFFF, true, 0xFFFFFFFF},
}
local FLAG_BITS = {"TORQUE_ENABLED", "MOVING", "FOOT_CONTACT", "OVERCURRENT", "JOINT_LIMIT",
                   "WATCHDOG", "ESTOP", "RX_ERROR"}
local DATA_BYTES = 15

local f = mrowa.fields
f.cs = ProtoField.uint8("mrowa.cs", "Chip-select")
f.leg = ProtoField.uint8("mrowa.leg", "Leg (0: the IMU)")
f.crc_name = ProtoField.string("mrowa.crc", "CRC")
f.duration = ProtoField.uint32("mrowa.duration_ns", "Transfer time (ns)")
f.req_seq = ProtoField.uint8("mrowa.req.seq", "Sequence")
f.req_cmd = ProtoField.uint8("mrowa.req.command", "Command", base.HEX, COMMANDS)
f.req_len = ProtoField.uint8("mrowa.req.length", "Payload length")
f.req_crc_ok = ProtoField.bool("mrowa.req.crc_ok", "CRC ok")
f.rsp_seq = ProtoField.uint8("mrowa.rsp.seq", "Sequence echo")
f.rsp_leg = ProtoField.uint8("mrowa.rsp.leg_echo", "Leg-ID echo")
f.rsp_cmd = ProtoField.uint8("mrowa.rsp.command", "Command answered", base.HEX, COMMANDS)
f.rsp_result = ProtoField.uint8("mrowa.rsp.result", "Result", base.HEX, RESULTS)
f.rsp_flags = ProtoField.string("mrowa.rsp.flags", "Flags")
f.rsp_crc_errors = ProtoField.uint8("mrowa.rsp.crc_errors", "CRC errors")
f.rsp_rejects = ProtoField.uint8("mrowa.rsp.rejects", "Rejects")
f.rsp_crc_ok = ProtoField.bool("mrowa.rsp.crc_ok", "CRC ok")
for _, name in ipairs({"q1_deg", "q2_deg", "q3_deg"}) do
  f["rsp_" .. name] = ProtoField.double("mrowa.rsp." .. name, name)
end
local PAYLOAD_FIELDS = {}
for _, fields in pairs(PAYLOADS) do
  for _, p in ipairs(fields) do
    if not PAYLOAD_FIELDS[p[1]] then
      local fld = p[4] == 1 and ProtoField.uint16("mrowa.req." .. p[1], p[1])
                  or ProtoField.double("mrowa.req." .. p[1], p[1])
      PAYLOAD_FIELDS[p[1]] = fld
      f["req_" .. p[1]] = fld
    end
  end
end

local function reflect(v, bits)
  local out = 0
  for _ = 1, bits do
    out = bitops.bor(bitops.lshift(out, 1), bitops.band(v, 1))
    v = bitops.rshift(v, 1)
  end
  return out
end

-- the CRC over data (a Lua string), bit by bit in the Williams model (refin = refout)
local function crc_of(spec, data)
  local width, poly, init, refin, xorout = spec[2], spec[3], spec[4], spec[5], spec[6]
  local mask = width == 32 and 0xFFFFFFFF or bitops.lshift(1, width) - 1
  local top = bitops.lshift(1, width - 1)
  local reg = init
  for i = 1, #data do
    local b = data:byte(i)
    if refin then b = reflect(b, 8) end
    reg = bitops.bxor(reg, bitops.lshift(b, width - 8))
    for _ = 1, 8 do
      if bitops.band(reg, top) ~= 0 then
        reg = bitops.band(bitops.bxor(bitops.lshift(reg, 1), poly), mask)
      else
        reg = bitops.band(bitops.lshift(reg, 1), mask)
      end
    end
  end
  if refin then reg = reflect(reg, width) end
  return bitops.band(bitops.bxor(reg, xorout), mask)
end

-- the CRC field in wire order (P3.3): MSB first unreflected, LSB first reflected
local function crc_field(spec, data)
  local v, n, out = crc_of(spec, data), spec[2] / 8, {}
  for i = n - 1, 0, -1 do out[#out + 1] = bitops.band(bitops.rshift(v, 8 * i), 0xFF) end
  if spec[5] then
    local r = {}
    for i = #out, 1, -1 do r[#r + 1] = out[i] end
    out = r
  end
  return string.char(table.unpack(out))
end

local function crc_ok(spec, tvb, data_id)
  if spec == nil then return nil end                     -- custom parameters: not checked
  local n = DATA_BYTES + spec[2] / 8
  if tvb:len() ~= n then return false end
  if spec[2] == 0 then return true end
  local data = string.char(data_id) .. tvb:raw(0, DATA_BYTES)
  return crc_field(spec, data) == tvb:raw(DATA_BYTES, n - DATA_BYTES)
end

local function signed16(v) if v >= 0x8000 then return v - 0x10000 end return v end

local function request(tvb, tree, leg, spec)
  local t = tree:add(mrowa, tvb(), "Request (MOSI)")
  local ok = crc_ok(spec, tvb, 0xA0 + leg)
  if ok ~= nil then t:add(f.req_crc_ok, ok) end
  if tvb:len() < 4 then return ok, "short" end
  t:add(f.req_len, tvb(1, 1))
  t:add(f.req_seq, tvb(2, 1))
  local code = tvb(3, 1):uint()
  t:add(f.req_cmd, tvb(3, 1))
  local i = 4
  for _, p in ipairs(PAYLOADS[code] or {}) do
    local name, size, is_signed, scale = p[1], p[2], p[3], p[4]
    if i + size > math.min(DATA_BYTES, tvb:len()) then break end
    local v = tvb(i, size):uint()
    if is_signed then v = signed16(v) end
    if scale == 1 then t:add(PAYLOAD_FIELDS[name], tvb(i, size), v)
    else t:add(PAYLOAD_FIELDS[name], tvb(i, size), v / scale) end
    i = i + size
  end
  return ok, (COMMANDS[code] or string.format("0x%02X", code)) .. " seq " .. tvb(2, 1):uint()
end

local function response(tvb, tree, leg, spec)
  local t = tree:add(mrowa, tvb(), "Response (MISO)")
  local ok = crc_ok(spec, tvb, 0xB0 + leg)
  if ok ~= nil then t:add(f.rsp_crc_ok, ok) end
  if tvb:len() < DATA_BYTES then return ok, "short" end
  t:add(f.rsp_seq, tvb(2, 1))
  t:add(f.rsp_leg, tvb(3, 1))
  t:add(f.rsp_cmd, tvb(4, 1))
  t:add(f.rsp_result, tvb(5, 1))
  local flags, names = tvb(6, 1):uint(), {}
  for b, name in ipairs(FLAG_BITS) do
    if bitops.band(flags, bitops.lshift(1, b - 1)) ~= 0 then names[#names + 1] = name end
  end
  t:add(f.rsp_flags, tvb(6, 1), #names > 0 and table.concat(names, "|") or "-")
  t:add(f.rsp_crc_errors, tvb(7, 1))
  t:add(f.rsp_rejects, tvb(8, 1))
  for k = 1, 3 do
    t:add(f["rsp_q" .. k .. "_deg"], tvb(7 + 2 * k, 2), signed16(tvb(7 + 2 * k, 2):uint()) / 100)
  end
  local r = tvb(5, 1):uint()
  return ok, RESULTS[r] or string.format("0x%02X", r)
end

function mrowa.dissector(tvb, pinfo, tree)
  if tvb:len() < 12 then return 0 end
  pinfo.cols.protocol = "MRÓWA"
  local cs, leg, crc_id = tvb(1, 1):uint(), tvb(2, 1):uint(), tvb(3, 1):uint()
  local n_mosi, n_miso = tvb(4, 2):uint(), tvb(6, 2):uint()
  local top = tree:add(mrowa, tvb(0, 12), "MRÓWA transfer")
  top:add(f.cs, tvb(1, 1))
  top:add(f.leg, tvb(2, 1))
  top:add(f.duration, tvb(8, 4))
  local spec = CRCS[crc_id]
  top:add(f.crc_name, tvb(3, 1), spec and spec[1] or "custom (not checked)")
  if leg == 0 then
    pinfo.cols.info = string.format("IMU (CS%d) %d bytes", cs, n_miso)
    return tvb:len()
  end
  local mosi, miso = tvb(12, n_mosi):tvb("MOSI"), tvb(12 + n_mosi, n_miso):tvb("MISO")
  local ok_q, what_q = request(mosi, tree, leg, spec)
  local ok_r, what_r = response(miso, tree, leg, spec)
  local function mark(ok) if ok == false then return " CRC BAD" end return "" end
  pinfo.cols.info = string.format("leg %d  MOSI %s%s  MISO %s%s", leg, what_q, mark(ok_q),
                                  what_r, mark(ok_r))
  return tvb:len()
end

DissectorTable.get("wtap_encap"):add(wtap_encaps.USER0, mrowa)
