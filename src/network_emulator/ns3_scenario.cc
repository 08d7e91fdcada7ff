// The paper's wireless scenario (Table 3) in ns-3: 802.11b DSSS ad hoc, DSR, UDP, random
// way-point, log-distance path loss with optional Nakagami fading, ARP entries pre-filled.
// Node 0 is the machine, node 1 the remote side, the others relay only.
//
// Compiled at run time through cppyy (network_emulator.ns3_engine): the simulator cannot call
// back into Python, so the per-packet callbacks live here. The reference protocol: a state packet
// every period from the start time, answered by the remote side the moment it arrives.
// The ns3 wheel has already loaded every module's headers (including them again here re-runs
// their static initialisers, which cling refuses).
#include <cstdio>
#include <sstream>
#include <string>
#include <thread>
#include <unistd.h>
#include <vector>

namespace excavator_ns3
{
using namespace ns3;

struct Scenario
{
    double data_rate_mbps = 11.0;
    bool mobile = true;
    double fixed_distance_m = 30.0;
    uint32_t nodes = 13;
    double area_m = 174.0;
    double speed_min_mps = 0.5;
    double speed_max_mps = 2.0;
    double pause_s = 1.0;
    double tx_power_dbm = 15.0;
    double sensitivity_dbm = -82.0;
    double path_loss_exponent = 3.0;
    double reference_loss_db = 40.05;
    bool fading = false;
    double nakagami_m = 1.0;
    // The machine's node stands where the simulated base is (MoveMachine), from the odometry's
    // origin: the fixed scenario's machine end, or the area's centre; it never moves by itself.
    bool machine_follows_base = false;
    uint32_t payload_bytes = 98;
    // A QoS ad hoc MAC (802.11e EDCA): each packet goes to the access category of its socket
    // priority (CoSend's), with that category's AIFS and contention window; else one DCF queue.
    bool qos = false;
    uint32_t run = 1;
    uint32_t packets = 2400;
    double period_s = 0.05;
    double start_s = 1.0;
    double tail_s = 3.0;
    // ns-3 attribute defaults set before the network is built, "Name=Value;Name=Value" (e.g.
    // "ns3::dsr::DsrRouting::LinkAcknowledgment=true"): for experiments on the mechanisms.
    std::string config_defaults;
    // Record every reference packet's events at the MACs and PHYs (TakeEvents).
    bool events = false;
};

// One row per state packet: send, arrival at the remote side, arrival of the answer at the
// machine (-1 = not delivered), machine-remote distance at the send time.
struct Records
{
    std::vector<double> state_send, state_recv, ctrl_recv, dist_m;
};

static Records* g_records = nullptr;
static Ptr<Socket> g_machine, g_remote;
static Ptr<MobilityModel> g_machine_pos, g_remote_pos;
static bool g_follows_base = false;
static Vector g_base_origin;
static Ipv4Address g_machine_addr, g_remote_addr;
static uint32_t g_payload = 98;
static const uint16_t PORT = 9;
// MPDUs enqueued at every node's MAC, by queue: BE, BK, VI, VO (AcIndex order), then the non-QoS one.
static std::vector<uint64_t> g_enqueued(5, 0);

static void
CountEnqueue(uint32_t queue, Ptr<const WifiMpdu> mpdu)
{
    ++g_enqueued[queue];
}

// A reference packet's payload: its sequence number, then (when there is room) a mark that tells
// the state packets from the answers wherever the packet is seen (only the size matters to ns-3).
static const uint8_t MARK[2][3] = {{0xE7, 0x3C, 0x96}, {0x96, 0x3C, 0xE7}};

static Ptr<Packet>
Tagged(uint32_t seq, uint32_t answer)
{
    std::vector<uint8_t> bytes(g_payload < 4 ? 4 : g_payload, 0);
    for (int k = 0; k < 4; ++k)
    {
        bytes[k] = (seq >> (8 * k)) & 0xff;
    }
    for (uint32_t k = 0; k < 3 && 4 + k < bytes.size(); ++k)
    {
        bytes[4 + k] = MARK[answer][k];
    }
    return Create<Packet>(bytes.data(), bytes.size());
}

static uint32_t
SeqOf(Ptr<Packet> packet)
{
    uint8_t head[4] = {0, 0, 0, 0};
    packet->CopyData(head, 4);
    return head[0] | (head[1] << 8) | (head[2] << 16) | (uint32_t(head[3]) << 24);
}

static void
SendState(uint32_t seq)
{
    g_records->state_send[seq] = Simulator::Now().GetSeconds();
    g_records->dist_m[seq] = g_machine_pos->GetDistanceFrom(g_remote_pos);
    g_machine->SendTo(Tagged(seq, 0), 0, InetSocketAddress(g_remote_addr, PORT));
}

static void
RemoteReceives(Ptr<Socket> socket)
{
    Ptr<Packet> packet;
    Address from;
    while ((packet = socket->RecvFrom(from)))
    {
        uint32_t seq = SeqOf(packet);
        if (seq < g_records->state_recv.size() && g_records->state_recv[seq] < 0)
        {
            g_records->state_recv[seq] = Simulator::Now().GetSeconds();
            socket->SendTo(Tagged(seq, 1), 0, InetSocketAddress(g_machine_addr, PORT));
        }
    }
}

static void
MachineReceives(Ptr<Socket> socket)
{
    Ptr<Packet> packet;
    Address from;
    while ((packet = socket->RecvFrom(from)))
    {
        uint32_t seq = SeqOf(packet);
        if (seq < g_records->ctrl_recv.size() && g_records->ctrl_recv[seq] < 0)
        {
            g_records->ctrl_recv[seq] = Simulator::Now().GetSeconds();
        }
    }
}

static std::string
DsssMode(double mbps)
{
    if (mbps == 5.5)
    {
        return "DsssRate5_5Mbps";
    }
    std::ostringstream name;
    name << "DsssRate" << int(mbps) << "Mbps";
    return name.str();
}

// Build the network (nodes, radios, mobility, DSR, addresses) and the two end sockets; the
// order of construction fixes the order of random draws, as in the reference runs.
static void
Build(const Scenario& s, Callback<void, Ptr<Socket>> machineReceives, Callback<void, Ptr<Socket>> remoteReceives)
{
    RngSeedManager::SetSeed(12345);
    RngSeedManager::SetRun(s.run);
    std::istringstream defaults(s.config_defaults);
    std::string setting;
    while (std::getline(defaults, setting, ';'))
    {
        std::string::size_type equals = setting.find('=');
        if (equals != std::string::npos)
        {
            Config::SetDefault(setting.substr(0, equals), StringValue(setting.substr(equals + 1)));
        }
    }
    g_payload = s.payload_bytes;
    NodeContainer nodes;
    nodes.Create(s.nodes);

    WifiHelper wifi;
    wifi.SetStandard(WIFI_STANDARD_80211b);
    YansWifiPhyHelper phy;
    YansWifiChannelHelper channel;
    channel.SetPropagationDelay("ns3::ConstantSpeedPropagationDelayModel");
    channel.AddPropagationLoss("ns3::LogDistancePropagationLossModel", "Exponent",
                               DoubleValue(s.path_loss_exponent), "ReferenceLoss",
                               DoubleValue(s.reference_loss_db));
    if (s.fading)
    {
        channel.AddPropagationLoss("ns3::NakagamiPropagationLossModel", "m0", DoubleValue(s.nakagami_m),
                                   "m1", DoubleValue(s.nakagami_m), "m2", DoubleValue(s.nakagami_m));
    }
    phy.SetChannel(channel.Create());
    phy.Set("TxPowerStart", DoubleValue(s.tx_power_dbm));
    phy.Set("TxPowerEnd", DoubleValue(s.tx_power_dbm));
    phy.Set("RxSensitivity", DoubleValue(s.sensitivity_dbm));
    WifiMacHelper mac;
    mac.SetType("ns3::AdhocWifiMac", "QosSupported", BooleanValue(s.qos));
    wifi.SetRemoteStationManager("ns3::ConstantRateWifiManager", "DataMode",
                                 StringValue(DsssMode(s.data_rate_mbps)), "ControlMode",
                                 StringValue("DsssRate1Mbps"));
    NetDeviceContainer devices = wifi.Install(phy, mac, nodes);
    g_enqueued.assign(5, 0);
    for (uint32_t i = 0; i < devices.GetN(); ++i)
    {
        Ptr<WifiMac> wifiMac = DynamicCast<WifiNetDevice>(devices.Get(i))->GetMac();
        if (s.qos)
        {
            for (uint32_t ac = 0; ac < 4; ++ac)
            {
                wifiMac->GetQosTxop(AcIndex(ac))->GetWifiMacQueue()->TraceConnectWithoutContext(
                    "Enqueue", MakeBoundCallback(&CountEnqueue, ac));
            }
        }
        else
        {
            wifiMac->GetTxop()->GetWifiMacQueue()->TraceConnectWithoutContext("Enqueue",
                                                                              MakeBoundCallback(&CountEnqueue, 4u));
        }
    }

    std::ostringstream uniform, speed, pause;
    uniform << "ns3::UniformRandomVariable[Min=0.0|Max=" << s.area_m << "]";
    speed << "ns3::UniformRandomVariable[Min=" << s.speed_min_mps << "|Max=" << s.speed_max_mps << "]";
    pause << "ns3::ConstantRandomVariable[Constant=" << s.pause_s << "]";
    ObjectFactory position;
    position.SetTypeId("ns3::RandomRectanglePositionAllocator");
    position.Set("X", StringValue(uniform.str()));
    position.Set("Y", StringValue(uniform.str()));
    Ptr<PositionAllocator> allocator = position.Create()->GetObject<PositionAllocator>();
    MobilityHelper moving;
    moving.SetMobilityModel("ns3::RandomWaypointMobilityModel", "Speed", StringValue(speed.str()), "Pause",
                            StringValue(pause.str()), "PositionAllocator", PointerValue(allocator));
    moving.SetPositionAllocator(allocator);
    double centre = s.area_m / 2.0;
    g_follows_base = s.machine_follows_base;
    g_base_origin = Vector(s.mobile ? centre : centre - s.fixed_distance_m / 2.0, centre, 0.0);
    if (s.mobile && !s.machine_follows_base)
    {
        moving.Install(nodes);
    }
    else
    {
        // The ends that stand still: the fixed scenario's two, or the machine's that follows the base.
        Ptr<ListPositionAllocator> ends = CreateObject<ListPositionAllocator>();
        ends->Add(g_base_origin);
        NodeContainer endpoints(nodes.Get(0));
        if (!s.mobile)
        {
            ends->Add(Vector(centre + s.fixed_distance_m / 2.0, centre, 0.0));
            endpoints.Add(nodes.Get(1));
        }
        MobilityHelper still;
        still.SetMobilityModel("ns3::ConstantPositionMobilityModel");
        still.SetPositionAllocator(ends);
        still.Install(endpoints);
        NodeContainer others;
        for (uint32_t k = endpoints.GetN(); k < s.nodes; ++k)
        {
            others.Add(nodes.Get(k));
        }
        moving.Install(others);
    }

    InternetStackHelper internet;
    DsrMainHelper dsrMain;
    DsrHelper dsr;
    internet.Install(nodes);
    dsrMain.Install(dsr, nodes);
    Ipv4AddressHelper address;
    address.SetBase("10.1.1.0", "255.255.255.0");
    Ipv4InterfaceContainer interfaces = address.Assign(devices);
    NeighborCacheHelper().PopulateNeighborCache();

    g_machine_addr = interfaces.GetAddress(0);
    g_remote_addr = interfaces.GetAddress(1);
    g_machine_pos = nodes.Get(0)->GetObject<MobilityModel>();
    g_remote_pos = nodes.Get(1)->GetObject<MobilityModel>();
    TypeId udp = UdpSocketFactory::GetTypeId();
    g_machine = Socket::CreateSocket(nodes.Get(0), udp);
    g_machine->Bind(InetSocketAddress(Ipv4Address::GetAny(), PORT));
    g_machine->SetRecvCallback(machineReceives);
    g_remote = Socket::CreateSocket(nodes.Get(1), udp);
    g_remote->Bind(InetSocketAddress(Ipv4Address::GetAny(), PORT));
    g_remote->SetRecvCallback(remoteReceives);
}

// Run the simulation up to until_s [s], then destroy it and let go of the end nodes' objects.
static void
RunUntilAndDestroy(double until_s)
{
    Simulator::Stop(Seconds(until_s));
    Simulator::Run();
    Simulator::Destroy();
    g_machine = nullptr;
    g_remote = nullptr;
    g_machine_pos = nullptr;
    g_remote_pos = nullptr;
}

// -- events: where a reference packet is at every moment, for the delay breakdown -----------------
// (seq, answer, kind, node, t, peer) per event; kind 0: handed to the node's MAC (MacTx), 1: a
// transmission attempt begins (PhyTxBegin), 2: received by the node's MAC (MacRx), 3: dropped by
// the MAC (MacTxDrop); 4: any other frame begins (see AttemptBegins); 5: a PHY decoded its frame
// (PhyRxEnd); 6: a PHY lost its frame (PhyRxDrop), followed by a kind 7 event with the reason.
// peer: the node a frame is addressed to (-1: a broadcast, or not a frame).
static std::vector<double> g_events;

static void
Note(double seq, double answer, double kind, std::string context, double peer)
{
    std::string::size_type first = context.find("/NodeList/") + 10;
    double node = std::stoul(context.substr(first, context.find('/', first) - first));
    for (double value : {seq, answer, kind, node, Simulator::Now().GetSeconds(), peer})
    {
        g_events.push_back(value);
    }
}

// The node a frame (a PSDU: MAC header first) is addressed to, -1 for a broadcast; the nodes'
// MAC addresses are 00:00:00:00:00:(node + 1).
static double
PeerOf(const std::vector<uint8_t>& psdu)
{
    return psdu.size() < 10 || psdu[9] == 0xff ? -1.0 : double(psdu[9]) - 1.0;
}

static std::vector<uint8_t>
BytesOf(Ptr<const Packet> packet)
{
    std::vector<uint8_t> bytes(packet->GetSize());
    packet->CopyData(bytes.data(), bytes.size());
    return bytes;
}

// Whether bytes are a reference packet's, noted as an event of the kind if so (psdu: a frame as
// the PHY sends it, whose receiver is noted too).
static bool
Seen(uint32_t kind, std::string context, const std::vector<uint8_t>& bytes, bool psdu = false)
{
    uint32_t size = bytes.size();
    for (uint32_t trailer : {0u, 4u})          // a PSDU ends with the frame check sequence
    {
        if (g_payload < 8 || size < g_payload + trailer)
        {
            continue;
        }
        const uint8_t* payload = bytes.data() + size - trailer - g_payload;
        for (uint32_t answer = 0; answer < 2; ++answer)
        {
            if (payload[4] == MARK[answer][0] && payload[5] == MARK[answer][1] && payload[6] == MARK[answer][2])
            {
                uint32_t seq = payload[0] | (payload[1] << 8) | (payload[2] << 16) | (uint32_t(payload[3]) << 24);
                Note(seq, answer, kind, context, psdu ? PeerOf(bytes) : -1.0);
                return true;
            }
        }
    }
    return false;
}

static void
HandedToMac(std::string context, Ptr<const Packet> packet)
{
    Seen(0, context, BytesOf(packet));
}

// Every other frame on the air (route discovery, DSR's own packets, ACKs) as kind 4, with the
// type of its first DSR option in place of seq (-1: none; 1 route request, 2 reply, 3 error, 32
// acknowledgement, 96 source route, 160 acknowledgement request) and its size [bytes] in place of
// answer. A DSR frame: MAC header (24 bytes), LLC (8), IP (20), DSR fixed header (8: next header,
// message type, source and destination ids, payload length), options.
static void
AttemptBegins(std::string context, Ptr<const Packet> packet, double power_w)
{
    std::vector<uint8_t> bytes = BytesOf(packet);
    if (!Seen(1, context, bytes, true))
    {
        double option = bytes.size() > 60 ? double(bytes[60]) : -1.0;
        Note(option, bytes.size(), 4, context, PeerOf(bytes));
    }
}

static void
MacReceived(std::string context, Ptr<const Packet> packet)
{
    Seen(2, context, BytesOf(packet));
}

static void
MacDropped(std::string context, Ptr<const Packet> packet)
{
    Seen(3, context, BytesOf(packet));
}

// A PHY decoded a reference packet's frame (kind 5; peer: the node it is addressed to).
static void
PhyDecoded(std::string context, Ptr<const Packet> packet)
{
    Seen(5, context, BytesOf(packet), true);
}

// A PHY lost a reference packet's frame (kind 6; peer: the node it is addressed to), and why:
// the reason (WifiPhyRxfailureReason) as a kind 7 event right after it, in place of peer.
static void
PhyLost(std::string context, Ptr<const Packet> packet, WifiPhyRxfailureReason reason)
{
    if (Seen(6, context, BytesOf(packet), true))
    {
        Note(-1.0, 0.0, 7, context, double(reason));
    }
}

static void
WatchEvents()
{
    g_events.clear();
    std::string device = "/NodeList/*/DeviceList/*/$ns3::WifiNetDevice/";
    Config::Connect(device + "Mac/MacTx", MakeCallback(&HandedToMac));
    Config::Connect(device + "Phy/PhyTxBegin", MakeCallback(&AttemptBegins));
    Config::Connect(device + "Mac/MacRx", MakeCallback(&MacReceived));
    Config::Connect(device + "Mac/MacTxDrop", MakeCallback(&MacDropped));
    Config::Connect(device + "Phy/PhyRxEnd", MakeCallback(&PhyDecoded));
    Config::Connect(device + "Phy/PhyRxDrop", MakeCallback(&PhyLost));
}

// The events recorded by the last Run with Scenario::events, flat.
std::vector<double>
TakeEvents()
{
    std::vector<double> out;
    out.swap(g_events);
    return out;
}

// Run the scenario with the reference protocol and return its records as one flat vector:
// state_send, state_recv, ctrl_recv, dist_m for each packet in turn.
std::vector<double>
Run(const Scenario& s)
{
    Records records;
    records.state_send.assign(s.packets, -1.0);
    records.state_recv.assign(s.packets, -1.0);
    records.ctrl_recv.assign(s.packets, -1.0);
    records.dist_m.assign(s.packets, -1.0);
    g_records = &records;
    Build(s, MakeCallback(&MachineReceives), MakeCallback(&RemoteReceives));
    if (s.events)
    {
        WatchEvents();
    }
    for (uint32_t seq = 0; seq < s.packets; ++seq)
    {
        Simulator::Schedule(Seconds(s.start_s + seq * s.period_s), &SendState, seq);
    }
    RunUntilAndDestroy(s.start_s + s.packets * s.period_s + s.tail_s);
    g_records = nullptr;

    std::vector<double> flat;
    flat.reserve(4 * s.packets);
    for (uint32_t seq = 0; seq < s.packets; ++seq)
    {
        flat.push_back(records.state_send[seq]);
        flat.push_back(records.state_recv[seq]);
        flat.push_back(records.ctrl_recv[seq]);
        flat.push_back(records.dist_m[seq]);
    }
    return flat;
}

// -- node movements: every node's course, for another model to replay ns-3's mobility ------------
static std::vector<double>* g_movements = nullptr;   // (node, t, x, y, vx, vy) per course change

static void
Record(uint32_t node, Ptr<const MobilityModel> model)
{
    Vector position = model->GetPosition();
    Vector velocity = model->GetVelocity();
    for (double value : {double(node), Simulator::Now().GetSeconds(), position.x, position.y, velocity.x, velocity.y})
    {
        g_movements->push_back(value);
    }
}

static void
CourseChanged(std::string context, Ptr<const MobilityModel> model)
{
    std::string::size_type first = context.find("/NodeList/") + 10;
    Record(std::stoul(context.substr(first, context.find('/', first) - first)), model);
}

static void
WatchMovements()
{
    for (uint32_t node = 0; node < NodeList::GetNNodes(); ++node)
    {
        Record(node, NodeList::GetNode(node)->GetObject<MobilityModel>());
    }
    Config::Connect("/NodeList/*/$ns3::MobilityModel/CourseChange", MakeCallback(&CourseChanged));
}

// The scenario's node movements up to until_s [s] without traffic (mobility draws from streams
// of its own, so they are the movements of a run with traffic): the state at time 0 and at every
// course change, as (node, t, x, y, vx, vy) one after the other.
std::vector<double>
Movements(const Scenario& s, double until_s)
{
    std::vector<double> movements;
    g_movements = &movements;
    Build(s, MakeCallback(&MachineReceives), MakeCallback(&RemoteReceives));
    Simulator::Schedule(Seconds(0.0), &WatchMovements);
    RunUntilAndDestroy(until_s);
    g_movements = nullptr;
    return movements;
}

// -- co-simulation: packets of any size sent at any time, the simulator advanced step by step ---
static std::vector<double> g_arrivals;      // (packet id, arrival time [s]) pairs since the last Take

// A delivery ends the current advance, so that the caller can react to it (send an answer) at
// the very time it arrived.
static void
Arrives(Ptr<Socket> socket)
{
    Ptr<Packet> packet;
    Address from;
    while ((packet = socket->RecvFrom(from)))
    {
        g_arrivals.push_back(double(SeqOf(packet)));
        g_arrivals.push_back(Simulator::Now().GetSeconds());
    }
    Simulator::Stop();
}

void
CoStart(const Scenario& s)
{
    g_arrivals.clear();
    Build(s, MakeCallback(&Arrives), MakeCallback(&Arrives));
}

static void
StopHere()
{
    Simulator::Stop();
}

// Run the simulator up to t [s], or up to the first delivery before that; returns the time
// reached [s].
double
CoAdvance(double t)
{
    Time until = Seconds(t);
    if (until > Simulator::Now())
    {
        EventId stop = Simulator::Schedule(until - Simulator::Now(), &StopHere);
        Simulator::Run();
        Simulator::Cancel(stop);
    }
    return Simulator::Now().GetSeconds();
}

// Send a packet of size bytes (at least 4: it carries its id) from the machine (up) or the
// remote side, now, at socket priority priority (802.1D user priority: 6 voice, 5 video, 0 best
// effort, 1 background; with Scenario::qos its access category).
void
CoSend(bool up, uint32_t size, uint32_t id, uint8_t priority)
{
    std::vector<uint8_t> bytes(size < 4 ? 4 : size, 0);
    for (int k = 0; k < 4; ++k)
    {
        bytes[k] = (id >> (8 * k)) & 0xff;
    }
    Ptr<Packet> packet = Create<Packet>(bytes.data(), bytes.size());
    Ptr<Socket> socket = up ? g_machine : g_remote;
    socket->SetIpTos(priority << 5);      // Wi-Fi's queue selection takes the user priority from the DS field
    socket->SetPriority(priority);
    socket->SendTo(packet, 0, InetSocketAddress(up ? g_remote_addr : g_machine_addr, PORT));
}

// MPDUs enqueued so far at all nodes' MACs: BE, BK, VI, VO, then the non-QoS queue.
std::vector<uint64_t>
CoEnqueued()
{
    return g_enqueued;
}

// Put the machine's node where the simulated base is, now: (x, y) [m] in the base's odometry
// frame, from its origin (see Scenario::machine_follows_base; ignored otherwise).
void
MoveMachine(double x, double y)
{
    if (g_follows_base)
    {
        g_machine_pos->SetPosition(Vector(g_base_origin.x + x, g_base_origin.y + y, 0.0));
    }
}

double
CoNow()
{
    return Simulator::Now().GetSeconds();
}

double
CoDistance()
{
    return g_machine_pos->GetDistanceFrom(g_remote_pos);
}

std::vector<double>
CoTake()
{
    std::vector<double> out;
    out.swap(g_arrivals);
    return out;
}

// -- real time: ns-3's real-time scheduler in a thread of its own, packets injected from outside --
// Every report is one line written to the output descriptor by the simulator thread:
//   "a ID SIM_S LAG_S" a packet delivered;  "l SIM_S DIST_M LAG_S" a periodic probe,
// where LAG_S is how far the simulator runs behind the wall clock [s] when it reports and DIST_M
// the distance between the machine and the remote side [m].
static int g_live_fd = 1;
static double g_probe_period_s = 0.1;
static std::thread* g_live_thread = nullptr;

static double
LagNow()
{
    Ptr<RealtimeSimulatorImpl> impl = DynamicCast<RealtimeSimulatorImpl>(Simulator::GetImplementation());
    return (impl->RealtimeNow() - Simulator::Now()).GetSeconds();
}

static void
Report(const char* line, int length)
{
    if (length > 0 && write(g_live_fd, line, length) < 0)
    {
        Simulator::Stop();       // the reader is gone: nothing more to simulate for
    }
}

static void
LiveArrives(Ptr<Socket> socket)
{
    Ptr<Packet> packet;
    Address from;
    while ((packet = socket->RecvFrom(from)))
    {
        char line[96];
        int n = std::snprintf(line, sizeof line, "a %u %.9f %.9f\n", SeqOf(packet),
                              Simulator::Now().GetSeconds(), LagNow());
        Report(line, n);
    }
}

static void
LiveProbe()
{
    char line[96];
    int n = std::snprintf(line, sizeof line, "l %.9f %.3f %.9f\n", Simulator::Now().GetSeconds(),
                          g_machine_pos->GetDistanceFrom(g_remote_pos), LagNow());
    Report(line, n);
    Simulator::Schedule(Seconds(g_probe_period_s), &LiveProbe);
}

// Build the scenario for real-time use (before LiveRun): reports go to descriptor fd.
void
LiveBuild(const Scenario& s, int fd, double probe_period_s)
{
    GlobalValue::Bind("SimulatorImplementationType", StringValue("ns3::RealtimeSimulatorImpl"));
    g_live_fd = fd;
    g_probe_period_s = probe_period_s;
    Build(s, MakeCallback(&LiveArrives), MakeCallback(&LiveArrives));
    Simulator::Schedule(Seconds(0.0), &LiveProbe);
}

// Start the simulator, paced by the wall clock, in its own thread.
void
LiveRun()
{
    g_live_thread = new std::thread([] { Simulator::Run(); });
}

static void
LiveSendNow(bool up, uint32_t size, uint32_t id, uint8_t priority)
{
    CoSend(up, size, id, priority);
}

// Send a packet now (wall clock) from another thread: ns-3 schedules it at its real time.
void
LiveSend(bool up, uint32_t size, uint32_t id, uint8_t priority)
{
    Simulator::ScheduleWithContext(up ? 0 : 1, Seconds(0.0), &LiveSendNow, up, size, id, priority);
}

// Move the machine's node now (wall clock) from another thread, as LiveSend.
void
LiveMoveMachine(double x, double y)
{
    Simulator::ScheduleWithContext(0, Seconds(0.0), &MoveMachine, x, y);
}

// Stop the simulator and wait for its thread.
void
LiveStop()
{
    if (g_live_thread != nullptr)
    {
        Simulator::ScheduleWithContext(0xffffffff, Seconds(0.0), &StopHere);
        g_live_thread->join();
        delete g_live_thread;
        g_live_thread = nullptr;
    }
}
} // namespace excavator_ns3
