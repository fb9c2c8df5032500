<?xml version="1.0" encoding="utf-8"?>
<!-- SPDX-License-Identifier: LGPL-2.1-or-later -->
<!-- GenICam description of tagpose-fakecam: a 5 MP Mono8 GigE Vision camera simulated on loopback
     by Aravis' ArvGvFakeCamera, whose frames tagpose renders (docs/CAMERA.md).

     Registers (big-endian, 32 bit) follow the map that ArvFakeCamera reads (arvfakecamera.h of
     Aravis 0.8), so its stream thread paces, sizes and triggers the frames; tagpose-fakecam reads
     the rest. Units of the raw registers:
       0x100 Width, 0x104 Height, 0x130 OffsetX, 0x134 OffsetY   pixels
       0x118 SensorHeight, 0x11c SensorWidth                       pixels (set from the camera file)
       0x110 Gain                                                  0.01 dB
       0x120 ExposureTime                                          µs
       0x124 acquisition (1 = running), 0x12c AcquisitionMode      -
       0x128 PixelFormat                                           PFNC code
       0x138 frame period                                          µs
       0x300 TriggerMode, 0x304 TriggerSource, 0x30c TriggerSoftware
       0x400 TagposeFramesSent (frames sent this acquisition, read-only)
       0x404 Gamma                                                 0.001
     Only what the simulation honours is described: Mono8, no binning, no auto features, a
     software trigger only. -->
<RegisterDescription
	ModelName="fakecam"
	VendorName="tagpose"
	ToolTip="tagpose simulated camera (tag array rendered by libtagpose)"
	StandardNameSpace="GEV"
	SchemaMajorVersion="1"
	SchemaMinorVersion="1"
	SchemaSubMinorVersion="0"
	MajorVersion="1"
	MinorVersion="0"
	SubMinorVersion="0"
	ProductGuid="6d3f1c0e-4a5b-4e8e-9a61-7461676f7365"
	VersionGuid="0f1e2d3c-4b5a-4697-8877-666173746361"
	xmlns="http://www.genicam.org/GenApi/Version_1_1"
	xmlns:xsi="http://www.w3.org/2001/XMLSchema-instance"
	xsi:schemaLocation="http://www.genicam.org/GenApi/Version_1_1 GenApiSchema_Version_1_1.xsd">

	<Category Name="Root" NameSpace="Standard">
		<pFeature>DeviceControl</pFeature>
		<pFeature>ImageFormatControl</pFeature>
		<pFeature>AcquisitionControl</pFeature>
		<pFeature>AnalogControl</pFeature>
		<pFeature>TransportLayerControl</pFeature>
	</Category>

	<!-- Device control: the GigE Vision bootstrap strings -->

	<Category Name="DeviceControl" NameSpace="Standard">
		<pFeature>DeviceVendorName</pFeature>
		<pFeature>DeviceModelName</pFeature>
		<pFeature>DeviceVersion</pFeature>
		<pFeature>DeviceManufacturerInfo</pFeature>
		<pFeature>DeviceSerialNumber</pFeature>
		<pFeature>DeviceUserID</pFeature>
	</Category>

	<StringReg Name="DeviceVendorName" NameSpace="Standard">
		<Address>0x48</Address>
		<Length>32</Length>
		<AccessMode>RO</AccessMode>
		<pPort>Device</pPort>
	</StringReg>

	<StringReg Name="DeviceModelName" NameSpace="Standard">
		<Address>0x68</Address>
		<Length>32</Length>
		<AccessMode>RO</AccessMode>
		<pPort>Device</pPort>
	</StringReg>

	<StringReg Name="DeviceVersion" NameSpace="Standard">
		<Address>0x88</Address>
		<Length>32</Length>
		<AccessMode>RO</AccessMode>
		<pPort>Device</pPort>
	</StringReg>

	<StringReg Name="DeviceManufacturerInfo" NameSpace="Standard">
		<Address>0xa8</Address>
		<Length>48</Length>
		<AccessMode>RO</AccessMode>
		<pPort>Device</pPort>
	</StringReg>

	<StringReg Name="DeviceSerialNumber" NameSpace="Standard">
		<Address>0xd8</Address>
		<Length>16</Length>
		<AccessMode>RO</AccessMode>
		<pPort>Device</pPort>
	</StringReg>

	<StringReg Name="DeviceUserID" NameSpace="Standard">
		<Address>0xe8</Address>
		<Length>16</Length>
		<AccessMode>RW</AccessMode>
		<pPort>Device</pPort>
	</StringReg>

	<!-- Image format control: a region of interest of the sensor, Mono8 only -->

	<Category Name="ImageFormatControl" NameSpace="Standard">
		<pFeature>SensorWidth</pFeature>
		<pFeature>SensorHeight</pFeature>
		<pFeature>WidthMax</pFeature>
		<pFeature>HeightMax</pFeature>
		<pFeature>Width</pFeature>
		<pFeature>Height</pFeature>
		<pFeature>OffsetX</pFeature>
		<pFeature>OffsetY</pFeature>
		<pFeature>PixelFormat</pFeature>
	</Category>

	<IntReg Name="SensorWidth" NameSpace="Standard">
		<ToolTip>Sensor width, pixels.</ToolTip>
		<Address>0x11c</Address>
		<Length>4</Length>
		<AccessMode>RO</AccessMode>
		<pPort>Device</pPort>
		<Sign>Unsigned</Sign>
		<Endianess>BigEndian</Endianess>
	</IntReg>

	<IntReg Name="SensorHeight" NameSpace="Standard">
		<ToolTip>Sensor height, pixels.</ToolTip>
		<Address>0x118</Address>
		<Length>4</Length>
		<AccessMode>RO</AccessMode>
		<pPort>Device</pPort>
		<Sign>Unsigned</Sign>
		<Endianess>BigEndian</Endianess>
	</IntReg>

	<!-- The largest Width and Height at the current offsets. -->
	<IntSwissKnife Name="WidthMax" NameSpace="Standard">
		<pVariable Name="SENSOR">SensorWidth</pVariable>
		<pVariable Name="OFFSET">OffsetXReg</pVariable>
		<Formula>SENSOR - OFFSET</Formula>
	</IntSwissKnife>

	<IntSwissKnife Name="HeightMax" NameSpace="Standard">
		<pVariable Name="SENSOR">SensorHeight</pVariable>
		<pVariable Name="OFFSET">OffsetYReg</pVariable>
		<Formula>SENSOR - OFFSET</Formula>
	</IntSwissKnife>

	<!-- The largest offsets at the current size. -->
	<IntSwissKnife Name="OffsetXMax" NameSpace="Custom">
		<pVariable Name="SENSOR">SensorWidth</pVariable>
		<pVariable Name="SIZE">WidthReg</pVariable>
		<Formula>SENSOR - SIZE</Formula>
	</IntSwissKnife>

	<IntSwissKnife Name="OffsetYMax" NameSpace="Custom">
		<pVariable Name="SENSOR">SensorHeight</pVariable>
		<pVariable Name="SIZE">HeightReg</pVariable>
		<Formula>SENSOR - SIZE</Formula>
	</IntSwissKnife>

	<!-- Width in steps of 4 keeps every row 32-bit aligned, as GStreamer wants it. -->
	<Integer Name="Width" NameSpace="Standard">
		<ToolTip>Width of the region of interest, pixels.</ToolTip>
		<pValue>WidthReg</pValue>
		<Min>64</Min>
		<pMax>WidthMax</pMax>
		<Inc>4</Inc>
	</Integer>

	<IntReg Name="WidthReg" NameSpace="Custom">
		<Address>0x100</Address>
		<Length>4</Length>
		<AccessMode>RW</AccessMode>
		<pPort>Device</pPort>
		<Sign>Unsigned</Sign>
		<Endianess>BigEndian</Endianess>
	</IntReg>

	<Integer Name="Height" NameSpace="Standard">
		<ToolTip>Height of the region of interest, pixels.</ToolTip>
		<pValue>HeightReg</pValue>
		<Min>64</Min>
		<pMax>HeightMax</pMax>
		<Inc>2</Inc>
	</Integer>

	<IntReg Name="HeightReg" NameSpace="Custom">
		<Address>0x104</Address>
		<Length>4</Length>
		<AccessMode>RW</AccessMode>
		<pPort>Device</pPort>
		<Sign>Unsigned</Sign>
		<Endianess>BigEndian</Endianess>
	</IntReg>

	<Integer Name="OffsetX" NameSpace="Standard">
		<ToolTip>Left edge of the region of interest on the sensor, pixels.</ToolTip>
		<pValue>OffsetXReg</pValue>
		<Min>0</Min>
		<pMax>OffsetXMax</pMax>
		<Inc>4</Inc>
	</Integer>

	<IntReg Name="OffsetXReg" NameSpace="Custom">
		<Address>0x130</Address>
		<Length>4</Length>
		<AccessMode>RW</AccessMode>
		<pPort>Device</pPort>
		<Sign>Unsigned</Sign>
		<Endianess>BigEndian</Endianess>
	</IntReg>

	<Integer Name="OffsetY" NameSpace="Standard">
		<ToolTip>Top edge of the region of interest on the sensor, pixels.</ToolTip>
		<pValue>OffsetYReg</pValue>
		<Min>0</Min>
		<pMax>OffsetYMax</pMax>
		<Inc>2</Inc>
	</Integer>

	<IntReg Name="OffsetYReg" NameSpace="Custom">
		<Address>0x134</Address>
		<Length>4</Length>
		<AccessMode>RW</AccessMode>
		<pPort>Device</pPort>
		<Sign>Unsigned</Sign>
		<Endianess>BigEndian</Endianess>
	</IntReg>

	<Enumeration Name="PixelFormat" NameSpace="Standard">
		<ToolTip>Format of the pixels sent: 8-bit mono.</ToolTip>
		<EnumEntry Name="Mono8" NameSpace="Standard">
			<Value>0x01080001</Value>
		</EnumEntry>
		<pValue>PixelFormatReg</pValue>
	</Enumeration>

	<IntReg Name="PixelFormatReg" NameSpace="Custom">
		<Address>0x128</Address>
		<Length>4</Length>
		<AccessMode>RW</AccessMode>
		<pPort>Device</pPort>
		<Sign>Unsigned</Sign>
		<Endianess>BigEndian</Endianess>
	</IntReg>

	<!-- Acquisition control -->

	<Category Name="AcquisitionControl" NameSpace="Standard">
		<pFeature>AcquisitionMode</pFeature>
		<pFeature>AcquisitionStart</pFeature>
		<pFeature>AcquisitionStop</pFeature>
		<pFeature>AcquisitionFrameRate</pFeature>
		<pFeature>TriggerSelector</pFeature>
		<pFeature>TriggerMode</pFeature>
		<pFeature>TriggerSource</pFeature>
		<pFeature>TriggerSoftware</pFeature>
		<pFeature>ExposureTime</pFeature>
		<pFeature>TagposeFramesSent</pFeature>
	</Category>

	<Enumeration Name="AcquisitionMode" NameSpace="Standard">
		<EnumEntry Name="Continuous" NameSpace="Standard">
			<Value>1</Value>
		</EnumEntry>
		<pValue>AcquisitionModeReg</pValue>
	</Enumeration>

	<IntReg Name="AcquisitionModeReg" NameSpace="Custom">
		<Address>0x12c</Address>
		<Length>4</Length>
		<AccessMode>RW</AccessMode>
		<pPort>Device</pPort>
		<Sign>Unsigned</Sign>
		<Endianess>BigEndian</Endianess>
	</IntReg>

	<Command Name="AcquisitionStart" NameSpace="Standard">
		<pValue>AcquisitionReg</pValue>
		<CommandValue>1</CommandValue>
	</Command>

	<Command Name="AcquisitionStop" NameSpace="Standard">
		<pValue>AcquisitionReg</pValue>
		<CommandValue>0</CommandValue>
	</Command>

	<IntReg Name="AcquisitionReg" NameSpace="Custom">
		<Address>0x124</Address>
		<Length>4</Length>
		<AccessMode>WO</AccessMode>
		<pPort>Device</pPort>
		<Sign>Unsigned</Sign>
		<Endianess>BigEndian</Endianess>
	</IntReg>

	<!-- Frames per second, held as a whole number of microseconds per frame. -->
	<Float Name="AcquisitionFrameRate" NameSpace="Standard">
		<ToolTip>Frame rate in free-running mode, Hz.</ToolTip>
		<pValue>AcquisitionFrameRateConverter</pValue>
		<Min>0.01</Min>
		<Max>120</Max>
		<Unit>Hz</Unit>
	</Float>

	<Converter Name="AcquisitionFrameRateConverter" NameSpace="Custom">
		<FormulaTo>1000000 / FROM + 0.5</FormulaTo>
		<FormulaFrom>1000000 / TO</FormulaFrom>
		<pValue>FramePeriod</pValue>
		<Slope>Decreasing</Slope>
	</Converter>

	<Integer Name="FramePeriod" NameSpace="Custom">
		<pValue>FramePeriodReg</pValue>
		<Min>8333</Min>
		<Max>100000000</Max>
	</Integer>

	<IntReg Name="FramePeriodReg" NameSpace="Custom">
		<Address>0x138</Address>
		<Length>4</Length>
		<AccessMode>RW</AccessMode>
		<pPort>Device</pPort>
		<Sign>Unsigned</Sign>
		<Endianess>BigEndian</Endianess>
	</IntReg>

	<!-- Frames the camera has sent in the current acquisition: what a test reads to know that
	     no frame went out between two software triggers, without waiting on a clock. -->
	<Integer Name="TagposeFramesSent" NameSpace="Custom">
		<ToolTip>Frames sent in the current (or the last) acquisition.</ToolTip>
		<pValue>TagposeFramesSentReg</pValue>
	</Integer>

	<IntReg Name="TagposeFramesSentReg" NameSpace="Custom">
		<Address>0x400</Address>
		<Length>4</Length>
		<AccessMode>RO</AccessMode>
		<pPort>Device</pPort>
		<Sign>Unsigned</Sign>
		<Endianess>BigEndian</Endianess>
	</IntReg>

	<Enumeration Name="TriggerSelector" NameSpace="Standard">
		<EnumEntry Name="FrameStart" NameSpace="Standard">
			<Value>0</Value>
		</EnumEntry>
		<pValue>TriggerSelectorValue</pValue>
	</Enumeration>

	<Integer Name="TriggerSelectorValue" NameSpace="Custom">
		<Value>0</Value>
	</Integer>

	<!-- On: one frame per TriggerSoftware command instead of free running. -->
	<Enumeration Name="TriggerMode" NameSpace="Standard">
		<EnumEntry Name="Off" NameSpace="Standard">
			<Value>0</Value>
		</EnumEntry>
		<EnumEntry Name="On" NameSpace="Standard">
			<Value>1</Value>
		</EnumEntry>
		<pValue>TriggerModeReg</pValue>
	</Enumeration>

	<IntReg Name="TriggerModeReg" NameSpace="Custom">
		<Address>0x300</Address>
		<Length>4</Length>
		<AccessMode>RW</AccessMode>
		<pPort>Device</pPort>
		<Sign>Unsigned</Sign>
		<Endianess>BigEndian</Endianess>
	</IntReg>

	<Enumeration Name="TriggerSource" NameSpace="Standard">
		<EnumEntry Name="Software" NameSpace="Standard">
			<Value>1</Value>
		</EnumEntry>
		<pValue>TriggerSourceReg</pValue>
	</Enumeration>

	<IntReg Name="TriggerSourceReg" NameSpace="Custom">
		<Address>0x304</Address>
		<Length>4</Length>
		<AccessMode>RW</AccessMode>
		<pPort>Device</pPort>
		<Sign>Unsigned</Sign>
		<Endianess>BigEndian</Endianess>
	</IntReg>

	<Command Name="TriggerSoftware" NameSpace="Standard">
		<pValue>TriggerSoftwareReg</pValue>
		<CommandValue>1</CommandValue>
	</Command>

	<IntReg Name="TriggerSoftwareReg" NameSpace="Custom">
		<Address>0x30c</Address>
		<Length>4</Length>
		<AccessMode>WO</AccessMode>
		<pPort>Device</pPort>
		<Sign>Unsigned</Sign>
		<Endianess>BigEndian</Endianess>
	</IntReg>

	<!-- Brightness scales with ExposureTime and 10^(Gain/20) (docs/CAMERA.md). -->
	<Float Name="ExposureTime" NameSpace="Standard">
		<ToolTip>Exposure time, µs.</ToolTip>
		<pValue>ExposureTimeConverter</pValue>
		<Min>10</Min>
		<Max>1000000</Max>
		<Unit>us</Unit>
	</Float>

	<Converter Name="ExposureTimeConverter" NameSpace="Custom">
		<FormulaTo>FROM + 0.5</FormulaTo>
		<FormulaFrom>TO</FormulaFrom>
		<pValue>ExposureTimeReg</pValue>
		<Slope>Increasing</Slope>
	</Converter>

	<IntReg Name="ExposureTimeReg" NameSpace="Custom">
		<Address>0x120</Address>
		<Length>4</Length>
		<AccessMode>RW</AccessMode>
		<pPort>Device</pPort>
		<Sign>Unsigned</Sign>
		<Endianess>BigEndian</Endianess>
	</IntReg>

	<!-- Analog control -->

	<Category Name="AnalogControl" NameSpace="Standard">
		<pFeature>Gain</pFeature>
		<pFeature>Gamma</pFeature>
	</Category>

	<!-- The encoding exponent: out = 255·(linear/255)^Gamma (SFNC's Gamma). -->
	<Float Name="Gamma" NameSpace="Standard">
		<ToolTip>Gamma correction of the pixel intensity: out = 255·(linear/255)^Gamma.</ToolTip>
		<pValue>GammaConverter</pValue>
		<Min>0.1</Min>
		<Max>4</Max>
	</Float>

	<Converter Name="GammaConverter" NameSpace="Custom">
		<FormulaTo>FROM * 1000 + 0.5</FormulaTo>
		<FormulaFrom>TO / 1000</FormulaFrom>
		<pValue>GammaReg</pValue>
		<Slope>Increasing</Slope>
	</Converter>

	<IntReg Name="GammaReg" NameSpace="Custom">
		<Address>0x404</Address>
		<Length>4</Length>
		<AccessMode>RW</AccessMode>
		<pPort>Device</pPort>
		<Sign>Unsigned</Sign>
		<Endianess>BigEndian</Endianess>
	</IntReg>

	<Float Name="Gain" NameSpace="Standard">
		<ToolTip>Analog gain, dB.</ToolTip>
		<pValue>GainConverter</pValue>
		<Min>0</Min>
		<Max>24</Max>
		<Unit>dB</Unit>
	</Float>

	<Converter Name="GainConverter" NameSpace="Custom">
		<FormulaTo>FROM * 100 + 0.5</FormulaTo>
		<FormulaFrom>TO / 100</FormulaFrom>
		<pValue>GainReg</pValue>
		<Slope>Increasing</Slope>
	</Converter>

	<IntReg Name="GainReg" NameSpace="Custom">
		<Address>0x110</Address>
		<Length>4</Length>
		<AccessMode>RW</AccessMode>
		<pPort>Device</pPort>
		<Sign>Unsigned</Sign>
		<Endianess>BigEndian</Endianess>
	</IntReg>

	<!-- Transport layer control -->

	<Category Name="TransportLayerControl" NameSpace="Standard">
		<pFeature>PayloadSize</pFeature>
		<pFeature>GevSCPSPacketSize</pFeature>
		<pFeature>TLParamsLocked</pFeature>
	</Category>

	<!-- Mono8: one byte per pixel, no padding. -->
	<IntSwissKnife Name="PayloadSize" NameSpace="Standard">
		<pVariable Name="WIDTH">WidthReg</pVariable>
		<pVariable Name="HEIGHT">HeightReg</pVariable>
		<Formula>WIDTH * HEIGHT</Formula>
	</IntSwissKnife>

	<!-- Stream channel 0 packet size (bootstrap register 0xd04, low 16 bits), bytes including
	     the IP and UDP headers; loopback carries up to 65500 without fragmenting. -->
	<Integer Name="GevSCPSPacketSize" NameSpace="Standard">
		<pValue>GevSCPSPacketSizeReg</pValue>
		<Min>576</Min>
		<Max>65500</Max>
		<Inc>4</Inc>
	</Integer>

	<MaskedIntReg Name="GevSCPSPacketSizeReg" NameSpace="Custom">
		<Address>0xd04</Address>
		<Length>4</Length>
		<AccessMode>RW</AccessMode>
		<pPort>Device</pPort>
		<LSB>31</LSB>
		<MSB>16</MSB>
		<Sign>Unsigned</Sign>
		<Endianess>BigEndian</Endianess>
	</MaskedIntReg>

	<Integer Name="TLParamsLocked" NameSpace="Standard">
		<Visibility>Invisible</Visibility>
		<Value>0</Value>
		<Min>0</Min>
		<Max>1</Max>
	</Integer>

	<Port Name="Device" NameSpace="Standard"/>

</RegisterDescription>
